# Needs the [mlflow] extra: pip install -e '.[mlflow]'. A local file store by default; set tracking_uri for a server.
_target_: lightning.pytorch.loggers.MLFlowLogger
experiment_name: advseg
run_name: ${run_name}
tracking_uri: file:${paths.output_dir}/mlruns
