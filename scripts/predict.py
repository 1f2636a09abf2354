"""Run a trained model on a recording: python scripts/predict.py ckpt_path=CKPT src=VIDEO format=video paths.output_dir=OUT"""

from advseg.cli.console import run

if __name__ == "__main__":
    run("predict")
