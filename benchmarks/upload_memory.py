"""Peak memory of the server for the worst uploads it accepts (and one it refuses).

Each case gets a fresh ``dempref serve`` on 127.0.0.1 (a free port, a temporary
database): a small upload first warms it up (imports, decoders), its peak
resident memory (``VmHWM``) is read once it has settled (the server's own start-up
work goes on in the background for some seconds), the case is uploaded, and the peak is
read again. The difference is what the upload cost, decoding included (ffmpeg
runs in its own process and is not counted). The worst accepted cases sit at
the limits of :mod:`dempref.app.uploads`:

- ``tall frames``: GIF frames of MAX_SIDE x MAX_FRAME_PIXELS / MAX_SIDE pixels, as
  many as the per-animation pixel budget allows;
- ``many frames``: 640 x 480 GIF frames up to the same budget (the strip keeps
  at most 121 small copies while streaming);
- ``largest body``: noise GIF frames as large as allowed, a body near the 64 MiB limit;
- ``zip bomb``: (25,000,000, 2) zeros as features, refused from the header;
- ``max features``: MAX_TRAJECTORIES x MAX_FEATURES features with small GIFs.

and the bombs it refuses, always at full size (``tests/hostile.py`` builds them):

- ``GIF disposal bomb``: 66 bytes whose second frame declares 13,000 x 13,000 with
  disposal 2 (Pillow allocated 640 MiB on seeking to it);
- ``GIF frame bomb``: 300,000 frames of 1 x 1 pixels (6.9 MB; Pillow took minutes);
- ``zip directory bomb``: one real array listed 1,000,000 times in the zip directory
  (55 MiB; ``zipfile`` parsed it for half a minute), refused by its size before it is
  read; and the same listed 18,000 times (1 MiB, under the largest archive accepted),
  refused from its end-of-central-directory record.

    python benchmarks/upload_memory.py                  # all cases at the limits
    python benchmarks/upload_memory.py --scale 0.05     # a quick run (CI)

The script exits 1 if an accepted case's increase is over ``--bound`` MiB, or a refused
case's over ``--refused-bound`` MiB or its answer slower than ``--refused-seconds``.
"""

import argparse
import io
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx2 as httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from hostile import gif_disposal_bomb, gif_of_tiny_frames, zip_directory_bomb  # noqa: E402


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def peak_mib(pid):
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmHWM")


def gif(width, height, n_frames):
    """A GIF of ``n_frames`` frames that differ (a moving band), compressible."""
    from PIL import Image

    frames = []
    for k in range(n_frames):
        image = Image.new("P", (width, height), 0)
        band = (k * 7) % max(1, height - 8)
        image.paste(1 + k % 200, (0, band, width, band + 8))
        frames.append(image)
    out = io.BytesIO()
    frames[0].save(out, format="GIF", save_all=True, append_images=frames[1:], duration=40)
    return out.getvalue()


def noise_gif(frames):
    """A GIF of grey-level noise frames: LZW cannot shrink them, the file is as large as
    its pixels."""
    from PIL import Image

    images = [Image.fromarray(f).convert("P") for f in frames]
    out = io.BytesIO()
    images[0].save(out, format="GIF", save_all=True, append_images=images[1:], duration=40)
    return out.getvalue()


def npz(**arrays):
    out = io.BytesIO()
    np.savez_compressed(out, **arrays)
    return out.getvalue()


def cases(scale):
    from dempref.app import uploads

    budget = int(uploads.MAX_ANIMATION_PIXELS * scale)
    tall_w = uploads.MAX_FRAME_PIXELS // uploads.MAX_SIDE
    tall = (tall_w, uploads.MAX_SIDE) if scale >= 1 else (int(tall_w * scale**0.5) or 1, 400)
    n_tall = max(1, budget // (tall[0] * tall[1]))
    features = np.random.default_rng(0).normal(size=(2, 3))
    small = gif(32, 32, 4)
    n_max = max(2, int(uploads.MAX_TRAJECTORIES * scale))
    yield (
        "tall frames",
        npz(features=features),
        [gif(*tall, n_tall), small],
        True,
        (f"{n_tall} frames of {tall[0]}x{tall[1]}"),
    )
    n_many = max(1, budget // (640 * 480))
    yield (
        "many frames",
        npz(features=features),
        [gif(640, 480, n_many), small],
        True,
        (f"{n_many} frames of 640x480"),
    )
    rng = np.random.default_rng(2)
    side = (tall_w, uploads.MAX_SIDE) if scale >= 1 else (64, 64)
    one = noise_gif([rng.integers(0, 256, (side[1], side[0]), dtype=np.uint8)])
    n_noise = max(2, int(60 * 2**20 * scale / len(one)))  # LZW grows noise: measure a frame
    noise = [rng.integers(0, 256, (side[1], side[0]), dtype=np.uint8) for _ in range(n_noise)]
    yield (
        "largest body",
        npz(features=features),
        [noise_gif(noise), small],
        True,
        (f"{n_noise} noise frames of {side[0]}x{side[1]}"),
    )
    yield (
        "zip bomb",
        npz(features=np.zeros((25_000_000, 2))),
        [small, small],
        False,
        ("(25,000,000, 2) zeros"),
    )
    yield (
        "GIF disposal bomb",
        npz(features=features),
        [gif_disposal_bomb(), small],
        False,
        "a 1x1 screen whose second frame declares 13000x13000, disposal 2",
    )
    yield (
        "GIF frame bomb",
        npz(features=features),
        [gif_of_tiny_frames(300_000), small],
        False,
        "300,000 frames of 1x1",
    )
    yield (
        "zip directory bomb",
        zip_directory_bomb(1_000_000),
        [small, small],
        False,
        "one array listed 1,000,000 times in the zip directory",
    )
    yield (
        "small directory bomb",
        zip_directory_bomb(18_000),
        [small, small],
        False,
        "one array listed 18,000 times, within the archive size (read from its end record)",
    )
    rng = np.random.default_rng(1)
    yield (
        "max features",
        npz(features=rng.normal(size=(n_max, uploads.MAX_FEATURES))),
        [small] * n_max,
        True,
        f"({n_max}, {uploads.MAX_FEATURES}) features, {n_max} GIFs",
    )


def post(url, archive, animations):
    files = [("features", ("set.npz", archive, "application/octet-stream"))]
    files += [("media", (f"{i}.gif", data, "image/gif")) for i, data in enumerate(animations)]
    return httpx.post(url + "/api/trajectory-sets", files=files, timeout=600)


def settled_peak_mib(pid, *, quiet=3.0, poll=0.5, limit=90.0):
    """The server's peak once its start-up work is over: a fresh server prepares in the
    background (its peak rose by ~70 MiB in the seconds after the warm-up upload, with no
    request), which would be counted as the upload's. Waits until the peak has not moved
    for ``quiet`` seconds (at most ``limit``)."""
    peak, still, deadline = peak_mib(pid), 0.0, time.monotonic() + limit
    while still < quiet and time.monotonic() < deadline:
        time.sleep(poll)
        now = peak_mib(pid)
        still = still + poll if now == peak else 0.0
        peak = now
    return peak


def measure(name, archive, animations, folder):
    port = free_port()
    process = subprocess.Popen(
        [sys.executable, "-m", "dempref", "serve", "--port", str(port), "--db",
         str(folder / f"{name.replace(' ', '-')}.sqlite"), "--query-set-size", "200",
         "--cache-dir", str(folder / "cache"), "--no-prerender"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                httpx.get(url + "/api/domains", timeout=2)
                break
            except httpx.HTTPError:
                if time.monotonic() > deadline or process.poll() is not None:
                    raise SystemExit("the server did not start") from None
                time.sleep(0.3)
        warm = post(url, npz(features=np.eye(2, 3)), [gif(32, 32, 3)] * 2)
        assert warm.status_code == 201, warm.text
        before = settled_peak_mib(process.pid)
        start = time.perf_counter()
        response = post(url, archive, animations)
        seconds = time.perf_counter() - start
        after = peak_mib(process.pid)
    finally:
        process.terminate()
        process.wait(30)
    return response, before, after, seconds


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scale", type=float, default=1.0, help="fraction of the limits")
    parser.add_argument("--bound", type=float, default=400.0, help="MiB an accepted upload may add")
    parser.add_argument(
        "--refused-bound", type=float, default=50.0, help="MiB a refused upload may add"
    )
    parser.add_argument(
        "--refused-seconds", type=float, default=2.0, help="seconds a refusal may take"
    )
    args = parser.parse_args()
    print(f"load average: {os.getloadavg()[0]:.2f}")
    over = False
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name, archive, animations, accepted, what in cases(args.scale):
            size = (len(archive) + sum(map(len, animations))) / 2**20
            response, before, after, seconds = measure(name, archive, animations, folder)
            expected = (201,) if accepted else (400, 413)
            ok = response.status_code in expected
            increase = after - before
            bound = args.bound if accepted else args.refused_bound
            slow = not accepted and seconds > args.refused_seconds
            over = over or increase > bound or not ok or slow
            print(
                f"{name:>12}: {what}; upload {size:.1f} MiB -> HTTP {response.status_code}"
                f"{'' if ok else f' (expected {expected})'} in {seconds:.1f} s; "
                f"peak RSS {before:.0f} -> {after:.0f} MiB (+{increase:.0f} MiB)"
            )
    print(
        f"bound: +{args.bound:.0f} MiB per upload, +{args.refused_bound:.0f} MiB and "
        f"{args.refused_seconds:g} s per refused upload: {'exceeded' if over else 'held'}"
    )
    return 1 if over else 0


if __name__ == "__main__":
    sys.exit(main())
