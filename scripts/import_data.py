"""Import DICOM / video / PNG recordings and annotations: python scripts/import_data.py src=PATH format=dicom out=DIR"""

from advseg.cli.console import run

if __name__ == "__main__":
    run("import_data")
