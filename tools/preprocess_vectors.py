#!/usr/bin/env python3
"""Reference vectors for vsn's CLIP preprocessing, made with Pillow and numpy exactly as the
reference does it (torchvision Resize(224, BICUBIC) on a PIL image, CenterCrop(224), ToTensor,
Normalize with CLIP's mean and std, all in float32).

  python3 tools/preprocess_vectors.py      (needs pillow and numpy)

Writes fixtures/preprocess/NAME.input.png (the 80x60 frame), NAME.crop.png (Pillow's 224x224
uint8 result) and fixtures/preprocess/vectors.json (sha256 of the float32 tensor, sample values).
"""
import hashlib
import json
import os

import numpy as np
from PIL import Image

MEAN = np.array([0.48145466, 0.4578275, 0.40821073], dtype=np.float32)
STD = np.array([0.26862954, 0.26130258, 0.27577711], dtype=np.float32)
OUT = "fixtures/preprocess"


def pattern():
    y, x = np.mgrid[0:60, 0:80]
    chans = [(x * 7 + y * 13 + c * 50 + (x * y) % 31) % 256 for c in range(3)]
    return np.stack(chans, axis=-1).astype(np.uint8)


def preprocess(frame):
    img = Image.fromarray(frame)
    w, h = img.size
    # torchvision Resize(224): the short side becomes 224, the long side int(224 * long / short).
    if w < h:
        size = (224, int(224 * h / w))
    else:
        size = (int(224 * w / h), 224)
    img = img.resize(size, Image.BICUBIC)
    left = int(round((img.size[0] - 224) / 2.0))
    top = int(round((img.size[1] - 224) / 2.0))
    crop = np.asarray(img.crop((left, top, left + 224, top + 224)))
    x = crop.astype(np.float32) / np.float32(255)
    x = (x - MEAN) / STD
    return crop, np.ascontiguousarray(x.transpose(2, 0, 1))


def main():
    os.makedirs(OUT, exist_ok=True)
    frames = {"pattern": pattern(), "render": np.asarray(Image.open("docs/ego-box-80x60.png").convert("RGB"))}
    doc = []
    for name, frame in frames.items():
        Image.fromarray(frame).save(f"{OUT}/{name}.input.png")
        crop, tensor = preprocess(frame)
        Image.fromarray(crop).save(f"{OUT}/{name}.crop.png")
        flat = tensor.astype("<f4").ravel()
        doc.append({
            "name": name,
            "tensor_sha256": hashlib.sha256(flat.tobytes()).hexdigest(),
            "samples": [[int(i), float(flat[i])] for i in [0, 1, 777, 50176, 100000, 150527]],
        })
    with open(f"{OUT}/vectors.json", "w") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
