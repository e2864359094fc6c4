#!/usr/bin/python3
"""Independent torch reference for the native DINOv2 (tests/features/dinov2_test.cpp).

The network is rebuilt from torch's own modules (nn.Conv2d, nn.Linear, nn.LayerNorm, nn.GELU,
F.interpolate) with the module names of transformers' Dinov2Model, so the weights the test writes
load with load_state_dict(strict=True). Attention is written as matmul + softmax (torch 1.13 has no
scaled_dot_product_attention). Everything runs in float64, so the difference measured is the
float32 error of the C++ code alone. The safetensors file is parsed here with json + numpy, not with
the C++ reader under test.

  dinov2_reference.py interp DIR    grid.npy (M, M, C) + cases.json [[h, w, mode], ...] -> interp_K.npy
  dinov2_reference.py resize DIR    image.npy (H, W, 3) + cases.json [[h, w], ...]     -> resize_K.npy
  dinov2_reference.py forward DIR   model.safetensors + args.json {heads, eps, cases: [{image, width,
                                    height, mode}]} -> patch_K.npy (h/P, w/P, C), cls_K.npy (C)
"""
import json
import math
import struct
import sys

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

MEAN = (0.485, 0.456, 0.406)
STD = (0.229, 0.224, 0.225)


def read_safetensors(path):
    with open(path, "rb") as f:
        blob = f.read()
    (n,) = struct.unpack("<Q", blob[:8])
    header = json.loads(blob[8 : 8 + n])
    data = blob[8 + n :]
    out = {}
    for name, e in header.items():
        if name == "__metadata__":
            continue
        b, end = e["data_offsets"]
        raw = data[b:end]
        if e["dtype"] == "F32":
            a = np.frombuffer(raw, "<f4").astype(np.float64)
        elif e["dtype"] == "F64":
            a = np.frombuffer(raw, "<f8").copy()
        elif e["dtype"] == "F16":
            a = np.frombuffer(raw, "<f2").astype(np.float64)
        elif e["dtype"] == "BF16":
            a = (np.frombuffer(raw, "<u2").astype(np.uint32) << 16).view(np.float32).astype(np.float64)
        else:
            raise ValueError(name + ": dtype " + e["dtype"])
        out[name] = torch.from_numpy(a.reshape(e["shape"]))
    return out


def interpolate_grid(grid, h, w, mode):
    """grid (1, C, M, M) -> (1, C, h, w) as transformers' interpolate_pos_encoding does."""
    m_h, m_w = grid.shape[-2:]
    if (h, w) == (m_h, m_w):
        return grid
    if mode == "size":  # current transformers
        out = F.interpolate(grid, size=(h, w), mode="bicubic", align_corners=False)
    else:  # transformers <= 4.4x, facebookresearch/dinov2: +0.1 against rounding
        out = F.interpolate(grid, scale_factor=((h + 0.1) / m_h, (w + 0.1) / m_w), mode="bicubic",
                            align_corners=False)
    assert tuple(out.shape[-2:]) == (h, w), out.shape
    return out


class LayerScale(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.lambda1 = nn.Parameter(torch.ones(c))


class SelfAttention(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.query, self.key, self.value = nn.Linear(c, c), nn.Linear(c, c), nn.Linear(c, c)


class SelfOutput(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.dense = nn.Linear(c, c)


class Attention(nn.Module):
    def __init__(self, c, heads):
        super().__init__()
        self.attention, self.output, self.heads = SelfAttention(c), SelfOutput(c), heads

    def forward(self, x):
        b, n, c = x.shape
        d = c // self.heads

        def split(t):
            return t.view(b, n, self.heads, d).transpose(1, 2)

        q, k, v = split(self.attention.query(x)), split(self.attention.key(x)), split(self.attention.value(x))
        att = torch.softmax(torch.matmul(q, k.transpose(-1, -2)) * d ** -0.5, dim=-1)
        ctx = torch.matmul(att, v).transpose(1, 2).reshape(b, n, c)
        return self.output.dense(ctx)


class Mlp(nn.Module):
    def __init__(self, c, hidden):
        super().__init__()
        self.fc1, self.act, self.fc2 = nn.Linear(c, hidden), nn.GELU(), nn.Linear(hidden, c)

    def forward(self, x):
        return self.fc2(self.act(self.fc1(x)))


class SwiGLU(nn.Module):
    def __init__(self, c, hidden):
        super().__init__()
        self.weights_in, self.weights_out = nn.Linear(c, 2 * hidden), nn.Linear(hidden, c)

    def forward(self, x):
        x1, x2 = self.weights_in(x).chunk(2, dim=-1)
        return self.weights_out(F.silu(x1) * x2)


class Layer(nn.Module):
    def __init__(self, c, heads, hidden, swiglu, eps):
        super().__init__()
        self.norm1 = nn.LayerNorm(c, eps=eps)
        self.attention = Attention(c, heads)
        self.layer_scale1 = LayerScale(c)
        self.norm2 = nn.LayerNorm(c, eps=eps)
        self.mlp = SwiGLU(c, hidden) if swiglu else Mlp(c, hidden)
        self.layer_scale2 = LayerScale(c)

    def forward(self, x):
        x = x + self.layer_scale1.lambda1 * self.attention(self.norm1(x))
        return x + self.layer_scale2.lambda1 * self.mlp(self.norm2(x))


class PatchEmbeddings(nn.Module):
    def __init__(self, c, p):
        super().__init__()
        self.projection = nn.Conv2d(3, c, kernel_size=p, stride=p)


class Embeddings(nn.Module):
    def __init__(self, c, p, m):
        super().__init__()
        self.cls_token = nn.Parameter(torch.zeros(1, 1, c))
        self.mask_token = nn.Parameter(torch.zeros(1, c))
        self.position_embeddings = nn.Parameter(torch.zeros(1, 1 + m * m, c))
        self.patch_embeddings = PatchEmbeddings(c, p)
        self.m = m

    def forward(self, pixels, mode):
        x = self.patch_embeddings.projection(pixels)  # (1, C, gh, gw)
        gh, gw = x.shape[-2:]
        x = x.flatten(2).transpose(1, 2)
        x = torch.cat((self.cls_token, x), dim=1)
        pos = self.position_embeddings
        c = pos.shape[-1]
        grid = pos[:, 1:].reshape(1, self.m, self.m, c).permute(0, 3, 1, 2)
        grid = interpolate_grid(grid, gh, gw, mode).permute(0, 2, 3, 1).reshape(1, -1, c)
        return x + torch.cat((pos[:, :1], grid), dim=1)


class Encoder(nn.Module):
    def __init__(self, layers):
        super().__init__()
        self.layer = nn.ModuleList(layers)


class Dinov2(nn.Module):
    def __init__(self, sd, heads, eps):
        super().__init__()
        c = sd["embeddings.cls_token"].shape[-1]
        p = sd["embeddings.patch_embeddings.projection.weight"].shape[-1]
        m = int(round(math.sqrt(sd["embeddings.position_embeddings"].shape[1] - 1)))
        depth = 0
        while "encoder.layer.%d.norm1.weight" % depth in sd:
            depth += 1
        swiglu = "encoder.layer.0.mlp.weights_in.weight" in sd
        hidden = (sd["encoder.layer.0.mlp.weights_in.weight"].shape[0] // 2 if swiglu
                  else sd["encoder.layer.0.mlp.fc1.weight"].shape[0])
        self.embeddings = Embeddings(c, p, m)
        self.encoder = Encoder([Layer(c, heads, hidden, swiglu, eps) for _ in range(depth)])
        self.layernorm = nn.LayerNorm(c, eps=eps)

    def forward(self, pixels, mode):
        x = self.embeddings(pixels, mode)
        for layer in self.encoder.layer:
            x = layer(x)
        return self.layernorm(x)


def to_nchw(img):
    return torch.from_numpy(img.astype(np.float64)).permute(2, 0, 1).unsqueeze(0)


def resize(x, h, w):
    if tuple(x.shape[-2:]) == (h, w):
        return x
    return F.interpolate(x, size=(h, w), mode="bilinear", align_corners=False, antialias=True)


def main():
    cmd, d = sys.argv[1], sys.argv[2]
    torch.set_num_threads(2)
    with torch.no_grad():
        if cmd == "interp":
            grid = torch.from_numpy(np.load(d + "/grid.npy").astype(np.float64)).permute(2, 0, 1).unsqueeze(0)
            for k, (h, w, mode) in enumerate(json.load(open(d + "/cases.json"))):
                out = interpolate_grid(grid, h, w, mode)[0].permute(1, 2, 0)
                np.save("%s/interp_%d.npy" % (d, k), out.numpy())
        elif cmd == "resize":
            x = to_nchw(np.load(d + "/image.npy"))
            for k, (h, w) in enumerate(json.load(open(d + "/cases.json"))):
                np.save("%s/resize_%d.npy" % (d, k), resize(x, h, w)[0].permute(1, 2, 0).numpy())
        elif cmd == "forward":
            args = json.load(open(d + "/args.json"))
            sd = read_safetensors(d + "/model.safetensors")
            model = Dinov2(sd, args["heads"], args["eps"]).double()
            model.load_state_dict(sd, strict=True)
            model.eval()
            mean = torch.tensor(MEAN, dtype=torch.float64).view(1, 3, 1, 1)
            std = torch.tensor(STD, dtype=torch.float64).view(1, 3, 1, 1)
            p = model.embeddings.patch_embeddings.projection.kernel_size[0]
            for k, case in enumerate(args["cases"]):
                h, w = case["height"], case["width"]
                x = resize(to_nchw(np.load(d + "/" + case["image"])), h, w)
                out = model((x - mean) / std, case["mode"])[0]
                np.save("%s/patch_%d.npy" % (d, k), out[1:].reshape(h // p, w // p, -1).numpy())
                np.save("%s/cls_%d.npy" % (d, k), out[0].numpy())
        else:
            raise SystemExit("unknown command " + cmd)


if __name__ == "__main__":
    main()
