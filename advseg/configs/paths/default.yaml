# Where things are read and written. Every verb accepts paths.output_dir=DIR.
root_dir: ${oc.env:ADVSEG_ROOT,.}
data_dir: ${paths.root_dir}/data
output_dir: ${paths.root_dir}/outputs/${task_name}/${now:%Y-%m-%d_%H-%M-%S}
