#!/usr/bin/env python3
"""PyTorch side of the `train_step` benchmark: the same hierarchical map
predictor (layer lists and state-dict names of datasets/fixtures/README.md §5),
64x64 crops, batch 8, one train-mode forward + CE losses + backward + Adam
(lr 2e-4, betas 0.5/0.999) per step, on the CPU with N threads or on CUDA.

Run: /usr/bin/python3 crates/l2m-nn/benches/torch/train_step.py [--threads 2] [--widths 0.25 1.0] [--device cpu|cuda]
Needs torch (Debian: apt-get install python3-torch). Nothing in the product depends on it.
"""
import argparse
import resource
import time

import torch
import torch.nn as nn
import torch.nn.functional as F



def peak_rss_mib():
    """This process's own peak RSS (VmHWM). ru_maxrss is not: after fork and
    exec, Linux carries the parent's high-water mark into it, so it reported
    the Rust benchmark's RSS whenever that was larger."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

def ch(c, w):
    return max(1, int(c * w + 0.5))


def cbr(i, o, k, p):
    return nn.Sequential(nn.Conv2d(i, o, k, padding=p), nn.BatchNorm2d(o), nn.ReLU(inplace=True))


class BasicBlock(nn.Module):
    def __init__(self, i, o, s):
        super().__init__()
        self.conv1 = nn.Conv2d(i, o, 3, s, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(o)
        self.conv2 = nn.Conv2d(o, o, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(o)
        self.downsample = None
        if s != 1 or i != o:
            self.downsample = nn.Sequential(nn.Conv2d(i, o, 1, s, bias=False), nn.BatchNorm2d(o))

    def forward(self, x):
        out = F.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        idt = x if self.downsample is None else self.downsample(x)
        return F.relu(out + idt)


def up(x):
    return F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=True)


class UnetBlock(nn.Module):
    def __init__(self, n_in, n_out, w):
        super().__init__()
        c64, c128, c256 = ch(64, w), ch(128, w), ch(256, w)
        self.layer0 = nn.Sequential(nn.Conv2d(n_in, c64, 7, 2, 3, bias=False), nn.BatchNorm2d(c64), nn.ReLU(inplace=True))
        self.layer1 = nn.Sequential(nn.MaxPool2d(3, 2, 1), nn.Sequential(BasicBlock(c64, c64, 1), BasicBlock(c64, c64, 1)))
        self.layer2 = nn.Sequential(BasicBlock(c64, c128, 2), BasicBlock(c128, c128, 1))
        self.layer3 = nn.Sequential(BasicBlock(c128, c256, 2), BasicBlock(c256, c256, 1))
        self.layer0_1x1 = cbr(c64, c64, 1, 0)
        self.layer1_1x1 = cbr(c64, c64, 1, 0)
        self.layer2_1x1 = cbr(c128, c128, 1, 0)
        self.layer3_1x1 = cbr(c256, c256, 1, 0)
        self.conv_up2 = cbr(c256 + c128, c256, 3, 1)
        self.conv_up1 = cbr(c256 + c64, c256, 3, 1)
        self.conv_up0 = cbr(c256 + c64, ch(128, w), 3, 1)
        self.conv_original_size0 = cbr(n_in, c64, 3, 1)
        self.conv_original_size1 = cbr(c64, c64, 3, 1)
        self.conv_original_size2 = cbr(ch(128, w) + c64, c64, 3, 1)
        self.conv_last = nn.Conv2d(c64, n_out, 1)

    def forward(self, x):
        s = self.conv_original_size1(self.conv_original_size0(x))
        l0 = self.layer0(x)
        l1 = self.layer1(l0)
        l2 = self.layer2(l1)
        l3 = self.layer3(l2)
        d = up(self.layer3_1x1(l3))
        d = up(self.conv_up2(torch.cat([d, self.layer2_1x1(l2)], 1)))
        d = up(self.conv_up1(torch.cat([d, self.layer1_1x1(l1)], 1)))
        d = up(self.conv_up0(torch.cat([d, self.layer0_1x1(l0)], 1)))
        return self.conv_last(self.conv_original_size2(torch.cat([d, s], 1)))


class Hierarchical(nn.Module):
    def __init__(self, w):
        super().__init__()
        self.unet1 = UnetBlock(3, 3, w)
        self.layer_imgSegm_in = cbr(27, 1, 1, 0)
        self.unet2 = UnetBlock(4, 27, w)

    def forward(self, occ, segm):
        o1 = self.unet1(occ)
        return o1, self.unet2(torch.cat([o1, self.layer_imgSegm_in(segm)], 1))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--widths", type=float, nargs="*", default=[0.25, 1.0])
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    a = ap.parse_args()
    if a.device == "cuda" and not torch.cuda.is_available():
        print(f"no cuda device for torch {torch.__version__}")
        return
    dev = torch.device(a.device)
    sync = torch.cuda.synchronize if a.device == "cuda" else (lambda: None)
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    b, s = a.batch, 64
    occ, segm = torch.rand(b, 3, s, s), torch.rand(b, 27, s, s)
    y_occ, y_sem = torch.randint(0, 3, (b, s, s)), torch.randint(0, 27, (b, s, s))
    for w in a.widths:
        m = Hierarchical(w).train().to(dev)
        opt = torch.optim.Adam(m.parameters(), lr=2e-4, betas=(0.5, 0.999))

        def step():
            # As ours: the batch goes in and the loss comes out every step.
            x1, x2, t1, t2 = (t.to(dev) for t in (occ, segm, y_occ, y_sem))
            opt.zero_grad(set_to_none=True)
            o1, o2 = m(x1, x2)
            loss = F.cross_entropy(o1, t1) + F.cross_entropy(o2, t2)
            loss.backward()
            opt.step()
            return loss.item()

        step()
        n = 3 if (w >= 0.5 and a.device == "cpu") else 10
        sync()
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n):
            step()
        sync()
        dt = (time.perf_counter() - t0) / n
        cpu = (time.process_time() - c0) / n
        rss = peak_rss_mib()
        print(f"torch {torch.__version__} hierarchical w={w}: {dt*1e3:.1f} ms/step, {b/dt:.2f} samples/s "
              f"(batch {b}, {s}x{s}, {a.device}, {a.threads} threads), CPU {cpu*1e3:.0f} ms/step, peak RSS {rss:.0f} MiB")


if __name__ == "__main__":
    main()
