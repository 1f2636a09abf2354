"""Run a trained model on a recording: python scripts/predict.py ckpt_path=CKPT src=VIDEO format=video paths.output_dir=OUT"""

from advseg.cli.entry import main

if __name__ == "__main__":
    main("predict", "advseg.cli.predict:predict")
