# python scripts/import_data.py src=PATH format=dicom|video|folder [annotations=FILE annotation_format=...] out=DIR
# Recordings (a file or a folder of them) and needle annotations -> the AdvSeg dataset format.
defaults:
  - _self_
  - paths: default
  - override hydra/job_logging: stdout

task_name: import_data
src: ???
format: dicom              # dicom | video | folder (PNG frames)
out: ???
annotations: null          # CVAT XML, COCO JSON, LabelMe JSON (file or folder) or a lines CSV
annotation_format: cvat_xml  # cvat_xml | coco_json | labelme | lines_csv
unannotated: skip          # skip: frames without annotation are left out; negative: kept as no-needle frames
needle_width_mm: 1.3       # width of a needle drawn as a line (18G)
pixel_spacing_mm: null     # [row_mm, col_mm]: required for video and folders (DICOM carries its own)
crop: region               # region: the DICOM ultrasound region; auto: find the imaging field; none
stride: 1                  # every n-th frame
start_s: null              # time range (s) of recordings with time stamps
end_s: null
name: null
overwrite: false

hydra:
  run:
    dir: ${paths.output_dir}
  output_subdir: null
  job:
    chdir: false
