"""Export a trained generator: python scripts/export.py ckpt_path=CKPT format=onnx|openvino|torchscript paths.output_dir=OUT"""

from advseg.cli.entry import main

if __name__ == "__main__":
    main("export", "advseg.export:export_cli")
