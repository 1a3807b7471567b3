"""Train the learned method's network (``perception/audio/learned.py``) and choose its detector.

1. Renders rooms of the room family, seeds ``--train`` (default 1000-3799) and ``--val``
   (3800-3899), never the reported rooms 1-60 nor the detector's training rooms 101-160, and
   keeps for each block the localizer's weighted per-band NormMUSIC spectra (``ioi ssl``'s
   defaults, the Kinect array) and which speakers talk in it.
2. Trains the network of eq. N1-N2 with torch (Adam, a cosine learning rate from 2e-3, batches
   of 64, the azimuths rotated by a multiple of 60 deg at random and, with ``--flip 1`` (the
   default), mirrored (azimuth a -> -a) in half the batches: the array's symmetries) on a
   binary cross-entropy against a target of exp(-d^2 / (2 * 4^2)) at each talking speaker (d
   in deg), with the directions within 10 deg of a speaker who is audible but not talking left
   out; with ``--tail-weight W`` the directions within 10 deg of a speaker who talked in the
   block before and is below 5 % of their level in this one weigh W (default 4; 1 weighs them
   as any other direction; the directions left out stay out); with ``--levels 1`` (the
   default) the network also reads eq. N0's level channels; keeps the epoch with the lowest
   validation loss.
3. Chooses the ``TalkerDetector``'s ``on`` and ``keep`` on the rooms 101-160 (``--detector-seeds``)
   by the rule of ``bench/tune_ssl_detector.py``: the largest mean recall among the pairs whose
   mean share of blocks with a source near a silent person only is at most 5 %, ties by
   precision. (On 101-120 alone the choice met the 5 % there and not on other rooms: docs/ssl.md.)

Writes the network (``-o``, default ``perception/audio/models/kinect7_net.npz``: the file
the package ships) and prints the choice. Torch is needed here only (``pip install torch``);
the package runs the network with numpy. About 25 minutes on two cores (the run of docs/ssl.md,
shared with a second training, took 81 minutes).

    python bench/train_ssl_net.py [--train 1000-3799] [--val 3800-3899] [--detector-seeds 101-160]
                                  [--epochs 14] [--context 1] [--levels 1] [--tail-weight 4]
                                  [--flip 1] [--channels 24] [-o FILE] [--json]

Rooms 161-220 and 221-280 are held out as well (the tests of docs/ssl.md's rules of the sixth
and seventh sessions).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from ssl_scores import score_room, seed_range  # noqa: E402
from validate_ssl import BAND, BLOCK, FS, NFFT  # noqa: E402

from ioi_fsm.perception.audio.arrays import PRESETS  # noqa: E402
from ioi_fsm.perception.audio.detection import SUBSPACE  # noqa: E402
from ioi_fsm.perception.audio.learned import DoaNet, TalkerDetector, level_inputs  # noqa: E402
from ioi_fsm.perception.audio.localizer import Localizer  # noqa: E402
from ioi_fsm.perception.simulation.room_family import active_blocks, draw_room, render_room  # noqa: E402

OUT = Path(__file__).resolve().parent.parent / "perception" / "audio" / "models" / "kinect7_net.npz"
ON = (0.03, 0.05, 0.07, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5)
KEEP = (0.01, 0.02, 0.03, 0.05, 0.07, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5)
TARGET_SD_DEG, MASK_DEG = 4.0, 10.0


def band_localizer() -> Localizer:
    """A localizer with ``ioi ssl``'s NormMUSIC defaults: its ``band_spectra`` are eq. N1's x_0
    (of all seven microphones: eq. C1 reports a failed one and does not leave it out)."""
    return Localizer(PRESETS["kinect7"], fs=FS, nfft=NFFT, band=BAND, method="normmusic", sources=SUBSPACE,
                     faulty="keep")


def rooms(seeds: range, say) -> list[dict]:  # type: ignore[no-untyped-def,type-arg]
    """Per room: the blocks' inputs (blocks, bands x elevations, azimuths; float16), eq. N0's
    level channels (blocks, 2 x bands), the scene, which speakers talk and which are audible
    per block, and the block times."""
    loc = band_localizer()
    hop = NFFT // 2
    size = NFFT + (BLOCK - 1) * hop
    out = []
    for k, seed in enumerate(seeds):
        scene = draw_room(seed)
        x, dry, _kind = render_room(scene, PRESETS["kinect7"].xyz, fs=FS)
        starts = list(range(0, x.shape[1] - size + 1, BLOCK * hop))
        loc.reset()             # each room is a stream (the localizer's running sums, if any)
        feats, levels, prev = [], [], None
        for s in starts:
            bands, power = loc.band_inputs(x[:, s:s + size])        # one STFT for both
            feats.append(bands.reshape(-1, bands.shape[-1]).astype(np.float16))
            uv, prev = level_inputs(power, prev)
            levels.append(uv.astype(np.float32))
        out.append({"scene": scene, "x": np.stack(feats), "levels": np.stack(levels), "starts": starts,
                    "active": active_blocks(dry, starts, size),
                    "audible": active_blocks(dry, starts, size, above=0.05)})
        if (k + 1) % 100 == 0:
            say(f"  {k + 1} of {len(seeds)} rooms")
    return out


def memory_needed(n_train: int, context: int, *, n_val: int = 0, n_detector: int = 0,
                  levels: int = 1, seconds: float = 6.0) -> float:
    """About the bytes the rooms take: each training room's float16 spectra, their stacked copy
    with the block before (``context``) and the float32 targets and masks; each validation room
    the same and, held whole as float32 tensors, its inputs (the level channels spread over the
    azimuths) twice and the network's activations; each detector room its spectra (float64)."""
    hop = NFFT // 2
    size = NFFT + (BLOCK - 1) * hop
    blocks = (int(seconds * FS) - size) // (BLOCK * hop) + 1
    bands, _power = band_localizer().band_inputs(np.zeros((len(PRESETS["kinect7"].positions), size)))
    n_az = bands.shape[-1]
    per_block = bands.size * 2 * (2 + context) + 2 * n_az * 4
    cin = bands.shape[0] * bands.shape[1] * (1 + context) + (2 * bands.shape[0] if levels else 0)
    val_block = per_block + 3 * 4 * cin * n_az
    detector_block = 8 * bands.shape[1] * n_az
    return float(blocks * (n_train * per_block + n_val * val_block + n_detector * detector_block))


def available_memory() -> float:
    """The memory this process may still take, in bytes: MemAvailable of /proc/meminfo (Linux),
    else the machine's memory, within a cgroup's limit where there is one; 0 where unknown."""
    have = 0.0
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    have = float(line.split()[1]) * 1024
    except OSError:
        pass
    if not have:
        try:
            have = float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):
            have = 0.0
    try:
        with open("/sys/fs/cgroup/memory.max") as fh:
            limit = fh.read().strip()
        if limit.isdigit():
            have = min(have, float(limit)) if have else float(limit)
    except OSError:
        pass
    return have


def save(net: DoaNet, path: Path) -> None:
    """``net`` written to ``path`` atomically (a temporary file beside it, then renamed)."""
    tmp = path.with_name(path.name + ".tmp.npz")
    try:
        net.save(tmp)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


def with_context(x: np.ndarray, context: int) -> np.ndarray:
    """Each block's input, and with ``context`` 1 the block before's (zeros for the first)."""
    if not context:
        return x
    prev = np.concatenate([np.zeros_like(x[:1]), x[:-1]])
    return np.concatenate([x, prev], axis=1)


def targets(room: dict, tail_weight: float = 1.0) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[type-arg]
    """Per block: the target over azimuth and the loss mask (0 near an audible, silent speaker;
    ``tail_weight`` near one who talked in the block before and is inaudible in this one)."""
    az = np.arange(360.0)
    n = len(room["starts"])
    y, m = np.zeros((n, 360), np.float32), np.ones((n, 360), np.float32)
    for b in range(n):
        left_out = np.zeros(360, bool)
        for k, sp in enumerate(room["scene"].speakers):
            d = np.abs((az - sp.azimuth_deg + 180.0) % 360.0 - 180.0)
            if room["active"][b][k]:
                y[b] = np.maximum(y[b], np.exp(-d ** 2 / (2 * TARGET_SD_DEG ** 2)))
            elif room["audible"][b][k]:
                left_out |= d <= MASK_DEG
            elif b and room["active"][b - 1][k]:
                m[b][d <= MASK_DEG] = tail_weight
        m[b][left_out] = 0.0          # whatever the speakers' order: left out wins
    return y, m


def train(tr: list[dict], va: list[dict], *, context: int, levels: int, tail_weight: float,  # type: ignore[type-arg]
          channels: int, epochs: int, say, flip: int = 1) -> tuple[list, float]:  # type: ignore[no-untyped-def,type-arg]
    """The network's layers (numpy), trained as the module's text says, and its best val loss."""
    import torch
    import torch.nn.functional as F
    from torch import nn
    torch.manual_seed(0)
    rng = np.random.default_rng(0)

    def stack(rs):  # type: ignore[no-untyped-def]
        # filled in place: a list of the rooms' inputs and its concatenation would hold them twice
        n = sum(len(r["x"]) for r in rs)
        xs = np.empty((n, rs[0]["x"].shape[1] * (1 + context), rs[0]["x"].shape[2]), np.float16)
        at = 0
        for r in rs:
            xs[at:at + len(r["x"])] = with_context(r["x"], context)
            at += len(r["x"])
        ys, ms = zip(*(targets(r, tail_weight) for r in rs))
        lvs = [r["levels"] for r in rs]
        return xs, np.concatenate(lvs), np.concatenate(ys), np.concatenate(ms)

    def inputs(x, lv):  # type: ignore[no-untyped-def]
        """A batch's input channels: the spectra, then (with levels) eq. N0's, over the azimuths."""
        x = torch.tensor(x, dtype=torch.float32)
        if not levels:
            return x
        lv = torch.tensor(lv, dtype=torch.float32)[:, :, None].expand(-1, -1, x.shape[2])
        return torch.cat([x, lv], dim=1)

    xtr, ltr, ytr, mtr = stack(tr)
    x_va, l_va, y_va, m_va = stack(va)
    xva, yva, mva = inputs(x_va, l_va), torch.tensor(y_va), torch.tensor(m_va)
    cin = xtr.shape[1] + (ltr.shape[1] if levels else 0)
    net = nn.Sequential(
        nn.Conv1d(cin, channels, 9, padding=4, padding_mode="circular"), nn.ReLU(),
        nn.Conv1d(channels, channels, 9, padding=8, dilation=2, padding_mode="circular"), nn.ReLU(),
        nn.Conv1d(channels, channels, 9, padding=16, dilation=4, padding_mode="circular"), nn.ReLU(),
        nn.Conv1d(channels, 1, 1))
    opt = torch.optim.Adam(net.parameters(), lr=2e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, epochs)
    best, best_state = math.inf, None
    t0 = time.time()
    for ep in range(epochs):
        net.train()
        order = rng.permutation(len(xtr))
        total = 0.0
        for i in range(0, len(order), 64):
            idx = order[i:i + 64]
            x = inputs(xtr[idx], ltr[idx])
            y, m = torch.tensor(ytr[idx]), torch.tensor(mtr[idx])
            shift = int(rng.integers(6)) * 60
            x, y, m = torch.roll(x, shift, 2), torch.roll(y, shift, 1), torch.roll(m, shift, 1)
            if flip and rng.random() < 0.5:     # the mirror y -> -y of the array: index i -> -i mod 360
                x, y, m = (torch.roll(torch.flip(v, [v.dim() - 1]), 1, v.dim() - 1) for v in (x, y, m))
            loss = (F.binary_cross_entropy_with_logits(net(x)[:, 0], y, reduction="none") * m).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        sched.step()
        net.eval()
        with torch.no_grad():
            out = F.binary_cross_entropy_with_logits(net(xva)[:, 0], yva, reduction="none")
            val = float((out * mva).mean())
        say(f"  epoch {ep + 1}/{epochs}: train loss {total / len(xtr):.4f}, val {val:.4f} "
            f"({time.time() - t0:.0f} s)")
        if val < best:
            best = val
            best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
    assert best_state is not None
    convs = [m for m in net if isinstance(m, nn.Conv1d)]
    keys = [k for k in best_state if k.endswith("weight")]
    layers = []
    for conv, key in zip(convs, keys):
        w = best_state[key].numpy().astype(float)
        b = best_state[key.replace("weight", "bias")].numpy().astype(float)
        layers.append((w, b, int(conv.dilation[0])))
    return layers, best


def choose(net: DoaNet, seeds: range, say) -> tuple[dict | None, list]:  # type: ignore[no-untyped-def,type-arg]
    """The detector's on and keep on rooms ``seeds`` (the module's rule), and every pair's row."""
    loc = Localizer(PRESETS["kinect7"], fs=FS, nfft=NFFT, band=BAND, method="learned",
                    sources=SUBSPACE, net=net)
    hop = NFFT // 2
    size = NFFT + (BLOCK - 1) * hop
    cached = []
    for seed in seeds:
        scene = draw_room(seed)
        x, dry, _kind = render_room(scene, PRESETS["kinect7"].xyz, fs=FS)
        starts = list(range(0, x.shape[1] - size + 1, BLOCK * hop))
        loc.reset()
        specs = [loc.spectrum(x[:, s:s + size]) for s in starts]
        cached.append((scene, starts, specs, active_blocks(dry, starts, size),
                       active_blocks(dry, starts, size, above=0.05)))
    rows = []
    for on, keep in itertools.product(ON, KEEP):
        if keep > on:
            continue
        per_room = []
        for scene, starts, specs, active, audible in cached:
            det = TalkerDetector(on=on, keep=keep)
            found = [[d["azimuth_deg"] for d in det.observe((s + size / 2) / FS, sp, loc)]
                     for s, sp in zip(starts, specs)]
            per_room.append(score_room(scene, active, audible, found))
        fig = {k: _mean([r[k] for r in per_room]) for k in ("recall", "recall_interfered", "precision",
                                                             "silent_false")}
        rows.append({"on": on, "keep": keep, **fig})
    ok = [r for r in rows if r["silent_false"] <= 0.05 and not math.isnan(r["recall"])]
    best = max(ok, key=lambda r: (r["recall"], -math.inf if math.isnan(r["precision"]) else r["precision"]),
               default=None)
    return best, rows


def _mean(values: list[float]) -> float:
    """The mean of the values that are numbers (a room without the figure gives NaN), or NaN."""
    vals = [v for v in values if not math.isnan(v)]
    return statistics.fmean(vals) if vals else math.nan


def _meet(a: range, b: range) -> bool:
    """Whether two ranges of seeds (step 1) share a seed."""
    return max(a.start, b.start) < min(a.stop, b.stop)


def _weight(text: str) -> float:
    """A loss weight: a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return v


def _positive(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a whole number >= 1")
    return v


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--train", type=seed_range, default=seed_range("1000-3799"),
                    help="the network's training rooms, FIRST-LAST (default 1000-3799)")
    ap.add_argument("--val", type=seed_range, default=seed_range("3800-3899"),
                    help="its validation rooms (default 3800-3899)")
    ap.add_argument("--detector-seeds", type=seed_range, default=seed_range("101-160"),
                    help="the rooms the detector's on and keep are chosen on (default 101-160)")
    ap.add_argument("--epochs", type=_positive, default=14, help="training epochs (default 14)")
    ap.add_argument("--context", type=int, choices=(0, 1), default=1, help="the block before as input too")
    ap.add_argument("--levels", type=int, choices=(0, 1), default=1,
                    help="eq. N0's level channels as input too (default 1)")
    ap.add_argument("--tail-weight", type=_weight, default=4.0,
                    help="the loss weight near a speaker who has just stopped (default 4)")
    ap.add_argument("--flip", type=int, choices=(0, 1), default=1,
                    help="mirror the azimuths in half the batches (default 1)")
    ap.add_argument("--channels", type=_positive, default=24, help="hidden channels per layer (default 24)")
    ap.add_argument("-o", "--output", type=Path, default=OUT,
                    help="the network file to write (default: the one the package ships)")
    ap.add_argument("--json", action="store_true", help="print the choice and every pair's figures as JSON")
    args = ap.parse_args()
    say = (lambda *a: None) if args.json else (lambda *a: print(*a, flush=True))
    try:
        import torch
    except ImportError:
        print("train_ssl_net: torch is needed to train (pip install torch)", file=sys.stderr)
        return 2
    torch.set_num_threads(2)
    tr_seeds, va_seeds, det_seeds = args.train, args.val, args.detector_seeds
    # the held-out rooms: 1-60 reported, 61-100, 161-220 and 221-280 the tests of docs/ssl.md's
    # rules (ranges compared by their ends: a range of a billion seeds is no set)
    held_out = (range(1, 101), range(161, 281))
    problems = []
    if any(_meet(r, range(1, 281)) for r in (tr_seeds, va_seeds)):
        problems.append("--train and --val: seeds 1-280 are the held-out and the detector's rooms")
    if _meet(tr_seeds, va_seeds):
        problems.append("--train and --val overlap: the validation rooms must be others")
    if any(_meet(det_seeds, r) for r in held_out):
        problems.append("--detector-seeds: seeds 1-100 and 161-280 are the held-out rooms")
    if _meet(det_seeds, tr_seeds) or _meet(det_seeds, va_seeds):
        problems.append("--detector-seeds overlap the network's rooms")
    out_dir = args.output.parent
    if args.output.is_dir() or not out_dir.is_dir():
        problems.append(f"-o {args.output}: {'a directory' if args.output.is_dir() else 'no such folder'}")
    elif args.output.exists() and not args.output.is_file():
        problems.append(f"-o {args.output}: not a regular file (a network is written to a file)")
    else:   # writable there? (found now, not after the training)
        probe = args.output.with_name(args.output.name + ".tmp.npz")
        try:
            with open(probe, "xb"):
                pass
            probe.unlink()
        except FileExistsError:
            problems.append(f"-o {args.output}: {probe} exists (a run that was stopped? remove it)")
        except OSError as exc:
            problems.append(f"-o {args.output}: cannot write there ({exc.strerror or exc})")
    n_tr, n_va = tr_seeds.stop - tr_seeds.start, va_seeds.stop - va_seeds.start
    n_det = det_seeds.stop - det_seeds.start
    need = memory_needed(n_tr, args.context, n_val=n_va, n_detector=n_det, levels=args.levels)
    have = available_memory()
    if have and need > 0.9 * have:
        problems.append(f"--train {tr_seeds.start}-{tr_seeds.stop - 1}, --val {va_seeds.start}-"
                        f"{va_seeds.stop - 1} and --detector-seeds {det_seeds.start}-{det_seeds.stop - 1}: "
                        f"{n_tr + n_va + n_det} rooms need about {need / 1e9:.1f} GB, this machine has "
                        f"{have / 1e9:.1f} GB available (fewer rooms)")
    if problems:
        for p in problems:
            print(f"train_ssl_net: {p}", file=sys.stderr)
        return 2
    say(f"rendering {n_tr} training and {n_va} validation rooms")
    args.train = f"{tr_seeds.start}-{tr_seeds.stop - 1}"
    args.val = f"{va_seeds.start}-{va_seeds.stop - 1}"
    tr, va = rooms(tr_seeds, say), rooms(va_seeds, say)
    say("training")
    layers, val = train(tr, va, context=args.context, levels=args.levels, tail_weight=args.tail_weight,
                        channels=args.channels, epochs=args.epochs, say=say, flip=args.flip)
    loc = band_localizer()
    meta = {"array": "kinect7", "positions": PRESETS["kinect7"].xyz.tolist(), "fs": FS, "nfft": NFFT,
            "band": list(BAND), "freq_window": loc.freq_window, "freq_stride": loc.freq_stride,
            "sources": SUBSPACE, "elevations_deg": loc.elevations, "snr_cap_db": loc.snr_cap_db,
            "azimuth_step_deg": loc.azimuth_step_deg, "context": args.context, "levels": args.levels,
            "tail_weight": args.tail_weight, "flip": args.flip,
            "trained_on": f"room family seeds {args.train} (validation {args.val})",
            "val_loss": round(val, 5), "epochs": args.epochs, "block_frames": BLOCK,
            "script": "bench/train_ssl_net.py"}
    net = DoaNet(tuple(layers), meta)
    # written now (a long training is not lost if the detector's choice is stopped), and again
    # with the choice; atomically, beside the output
    save(net, args.output)
    det_text = f"{det_seeds.start}-{det_seeds.stop - 1}"
    say(f"wrote {args.output} (no detector choice yet); choosing the detector on rooms {det_text}")
    best, rows = choose(net, det_seeds, say)
    if best is not None and not best["recall"] > 0:
        best = None                     # a detector that finds nothing is no choice
    if best is not None:
        meta["detector"] = {"on": best["on"], "keep": best["keep"],
                            "chosen_on": f"room family seeds {det_text}"}
        save(DoaNet(tuple(layers), meta), args.output)
    if best is None:
        print("train_ssl_net: no (on, keep) pair finds a talker with the silent-person rate within 5 % "
              f"on rooms {det_text}; "
              f"wrote {args.output} without a detector choice (TalkerDetector's defaults apply)",
              file=sys.stderr)
        if args.json:
            from ioi_fsm.cli import strict_json
            print(json.dumps(strict_json({"val_loss": val, "choice": None, "rows": rows,
                                          "output": str(args.output)})))
        return 1
    if args.json:
        from ioi_fsm.cli import strict_json
        out = {"val_loss": val, "choice": best, "rows": rows, "output": str(args.output)}
        print(json.dumps(strict_json(out)))   # NaN (no rooms to a figure) as null
    else:
        for r in sorted(rows, key=lambda r: -r["recall"])[:8]:
            print(f"  on {r['on']:.2f} keep {r['keep']:.2f}: recall {100 * r['recall']:.1f} %, "
                  f"silent {100 * r['silent_false']:.1f} %, precision {100 * r['precision']:.1f} %")
        print(f"chosen: on {best['on']}, keep {best['keep']} (recall {100 * best['recall']:.1f} %, "
              f"silent {100 * best['silent_false']:.1f} %); wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
