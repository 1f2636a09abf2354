"""Self-training on an unlabelled recording: python scripts/selftrain.py ckpt_path=CKPT frames=DIR paths.output_dir=OUT"""

from advseg.cli.console import run

if __name__ == "__main__":
    run("selftrain")
