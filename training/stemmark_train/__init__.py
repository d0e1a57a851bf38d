"""stemmark_train: trains stemmark's built-in SEP likelihood network on a stemmark export and
writes it as ONNX under the model contract (see README.md)."""

__version__ = "0.1.0"
