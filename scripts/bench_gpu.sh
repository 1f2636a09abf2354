#!/usr/bin/env bash
# GPU benchmark set (about 8 minutes on one H100): 512 x 512 UNet++/resnet34, fp32 and bf16
# autocast with channels_last, Lightning vs bare steps, throughput and batch-1 inference latency, and the
# inference backends (eager, fp16 autocast, torch.compile, ONNX Runtime CUDA) into benchmarks/inference_cuda.md.
# Run from the repository root on a machine with a CUDA GPU: bash scripts/bench_gpu.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
[ -x "$PY" ] || PY=python3
export NO_ALBUMENTATIONS_UPDATE=1
common=(--device cuda --size 512 --throughput-sizes 256 512 --batch 8 --steps 20 --arch unetplusplus --encoder resnet34 --latency-size 512)
timeout 200 "$PY" scripts/bench_train.py "${common[@]}" --precision fp32 --tag _fp32
timeout 200 "$PY" scripts/bench_train.py "${common[@]}" --precision bf16 --channels-last --tag _bf16_cl
# Inference backends on the GPU without TensorRT: eager fp32 / fp16 autocast, torch.compile, ONNX Runtime CUDA
timeout 240 "$PY" scripts/bench_infer.py --device cuda --repeats 50
