#!/usr/bin/env python3
"""Exports a CLIP image tower to ONNX in vsn's encoder contract, on a machine with internet.

  pip install torch onnx git+https://github.com/openai/CLIP.git
  python3 tools/export_clip.py --variant RN50 --out clip_rn50_visual.onnx
  vsn encode --model clip_rn50_visual.onnx docs/ego-box-80x60.png --out emb.parquet   # checks the contract

The paper's encoder is RN50 with its attention pooling kept (1024-d output), in fp32 on the CPU
(the reference ran fp16 on GPU). Other variants (RN101, RN50x4, ViT-B/32, ...) export the same way.
The model input is the CLIP-normalised 224x224 image that vsn's preprocessing produces, so
the export contains no preprocessing.

This script was written without network access and has not been run here; the commands it
uses are the public `clip.load` and `torch.onnx.export` APIs.
"""
import argparse

import torch
import clip


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--variant", default="RN50", help="a name from clip.available_models()")
    parser.add_argument("--out", required=True)
    parser.add_argument("--opset", type=int, default=17)
    args = parser.parse_args()
    model, _ = clip.load(args.variant, device="cpu", jit=False)
    visual = model.visual.float().eval()
    example = torch.zeros(1, 3, 224, 224)
    with torch.no_grad():
        dim = visual(example).shape[-1]
        torch.onnx.export(
            visual,
            example,
            args.out,
            opset_version=args.opset,
            input_names=["image"],
            output_names=["embedding"],
            dynamic_axes={"image": {0: "N"}, "embedding": {0: "N"}},
        )
    print(f"wrote {args.out}: input image [N, 3, 224, 224], output embedding [N, {dim}]")


if __name__ == "__main__":
    main()
