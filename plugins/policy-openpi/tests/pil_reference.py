"""Makes pil_reference.json: openpi-client's resize_with_pad (Pillow, bilinear)
of a fixed pattern, channels first, for the Rust client to agree with.

    python -m venv v && v/bin/pip install pillow numpy && v/bin/python tests/pil_reference.py
"""
import json
import pathlib

import numpy as np
from PIL import Image


def pattern(w, h):
    x = np.arange(w)[None, :, None]
    y = np.arange(h)[:, None, None]
    c = np.arange(3)[None, None, :]
    return ((x * 37 + y * 91 + c * 53 + (x * y) % 17) % 256).astype(np.uint8)


def resize_with_pad(image, height, width):
    # openpi_client.image_tools._resize_with_pad_pil, for one image.
    cur_width, cur_height = image.size
    if cur_width == width and cur_height == height:
        return image
    ratio = max(cur_width / width, cur_height / height)
    resized_height = int(cur_height / ratio)
    resized_width = int(cur_width / ratio)
    resized = image.resize((resized_width, resized_height), resample=Image.BILINEAR)
    out = Image.new(resized.mode, (width, height), 0)
    out.paste(resized, (max(0, int((width - resized_width) / 2)), max(0, int((height - resized_height) / 2))))
    return out


cases = []
for w, h, width, height in [(80, 50, 32, 32), (10, 7, 32, 32), (64, 48, 40, 40), (61, 93, 24, 24)]:
    img = resize_with_pad(Image.fromarray(pattern(w, h)), height, width)
    chw = np.asarray(img).transpose(2, 0, 1)
    cases.append({"w": w, "h": h, "width": width, "height": height, "chw": chw.flatten().tolist()})
pathlib.Path(__file__).with_name("pil_reference.json").write_text(json.dumps(cases))
