"""onnxruntime (Python) on the same ONNX file as `examples/network_timing.rs`, for the
side-by-side figure of the built-in network (benches/README.md):

    cargo run --release --example network_timing -- assets/network/stemmark-sep.onnx 20 2
    python benches/reference_network.py assets/network/stemmark-sep.onnx 20 2

Times the best and median of RUNS inferences (after one warm-up) on a 4x512x512 input and on
a 4x496x656 input (a 1296x966 frame downsampled by 2 and padded to the stride 16, as stemmark
runs it), with THREADS intra-op threads. Needs numpy and onnxruntime (the training package's
test extras).
"""

import sys
import time

import numpy as np
import onnxruntime as ort


def timed(session, x, runs):
    session.run(None, {"input": x})
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        session.run(None, {"input": x})
        times.append((time.perf_counter() - start) * 1e3)
    times.sort()
    return times[0], times[len(times) // 2]


def main():
    model = sys.argv[1] if len(sys.argv) > 1 else "assets/network/stemmark-sep.onnx"
    runs = int(sys.argv[2]) if len(sys.argv) > 2 else 10
    threads = int(sys.argv[3]) if len(sys.argv) > 3 else 2
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    session = ort.InferenceSession(model, options, providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(0)
    for h, w in [(512, 512), (496, 656)]:
        x = rng.random((1, 4, h, w), dtype=np.float32)
        best, median = timed(session, x, runs)
        print(f"onnxruntime {ort.__version__}, {threads} threads; 4x{h}x{w}: best {best:.1f} ms, "
              f"median {median:.1f} ms ({1e3 / median:.1f}/s)")


if __name__ == "__main__":
    main()
