#!/usr/bin/env python3
"""Makes the small ONNX encoders in fixtures/ (needs onnx and numpy; seeded, so the bytes are stable).

  python3 tools/make_fixture_encoder.py

fixtures/encoder_tiny.onnx     the embedded default and test encoder: the vsn encoder contract
                               (input "image" float32 [N, 3, 224, 224], CLIP-normalised RGB; output
                               "embedding" float32 [N, 64]): two strided convolutions, ReLU,
                               global average pooling and a linear layer, random weights (seed 0).
fixtures/encoder_bad_shape.onnx the same network with a [N, 3, 64, 64] input, for contract tests.
fixtures/encoder_tiny.expected.json  its embedding of the preprocessing fixture's pattern frame,
                               computed with onnx's reference evaluator.
"""
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper


def encoder(side, dim=64, seed=0):
    rng = np.random.default_rng(seed)
    w1 = (rng.standard_normal((16, 3, 8, 8)) * 0.05).astype(np.float32)
    b1 = np.zeros(16, np.float32)
    w2 = (rng.standard_normal((32, 16, 4, 4)) * 0.05).astype(np.float32)
    b2 = np.zeros(32, np.float32)
    w3 = (rng.standard_normal((32, dim)) * 0.1).astype(np.float32)
    b3 = (rng.standard_normal(dim) * 0.01).astype(np.float32)
    nodes = [
        helper.make_node("Conv", ["image", "w1", "b1"], ["c1"], strides=[8, 8]),
        helper.make_node("Relu", ["c1"], ["r1"]),
        helper.make_node("Conv", ["r1", "w2", "b2"], ["c2"], strides=[4, 4]),
        helper.make_node("Relu", ["c2"], ["r2"]),
        helper.make_node("GlobalAveragePool", ["r2"], ["p"]),
        helper.make_node("Flatten", ["p"], ["f"]),
        helper.make_node("Gemm", ["f", "w3", "b3"], ["embedding"]),
    ]
    inits = [numpy_helper.from_array(a, n) for a, n in [(w1, "w1"), (b1, "b1"), (w2, "w2"), (b2, "b2"), (w3, "w3"), (b3, "b3")]]
    graph = helper.make_graph(
        nodes,
        "vsn_tiny_encoder",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, ["N", 3, side, side])],
        [helper.make_tensor_value_info("embedding", TensorProto.FLOAT, ["N", dim])],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], producer_name="vsn-fixture")
    model.ir_version = 8
    onnx.checker.check_model(model)
    return model


def expected_embedding(model):
    """The fixture encoder's embedding of fixtures/preprocess/pattern.crop.png, computed by
    onnx's pure-numpy reference evaluator (a second implementation, for checking ONNX Runtime)."""
    from onnx.reference import ReferenceEvaluator
    from PIL import Image

    mean = np.array([0.48145466, 0.4578275, 0.40821073], dtype=np.float32)
    std = np.array([0.26862954, 0.26130258, 0.27577711], dtype=np.float32)
    crop = np.asarray(Image.open("fixtures/preprocess/pattern.crop.png").convert("RGB"))
    x = ((crop.astype(np.float32) / np.float32(255) - mean) / std).transpose(2, 0, 1)[None]
    (out,) = ReferenceEvaluator(model).run(None, {"image": np.ascontiguousarray(x)})
    return [float(v) for v in out[0]]


def main():
    model = encoder(224)
    onnx.save(model, "fixtures/encoder_tiny.onnx")
    import json

    with open("fixtures/encoder_tiny.expected.json", "w") as f:
        json.dump({"input": "fixtures/preprocess/pattern.input.png", "embedding": expected_embedding(model)}, f)
        f.write("\n")
    onnx.save(encoder(64), "fixtures/encoder_bad_shape.onnx")
    print("wrote fixtures/encoder_tiny.onnx and fixtures/encoder_bad_shape.onnx", file=sys.stderr)


if __name__ == "__main__":
    main()
