"""Export a trained generator: python scripts/export.py ckpt_path=CKPT format=onnx|openvino|torchscript paths.output_dir=OUT"""

from advseg.cli.console import run

if __name__ == "__main__":
    run("export")
