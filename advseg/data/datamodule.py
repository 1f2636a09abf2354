"""PyTorch dataset and the LightningDataModule used by training, evaluation and sweeps."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import lightning.pytorch as pl
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from .augment import build_augmentation
from .check import check_dataset
from .crop import find_imaging_region
from .format import (
    IMAGE_DIR,
    LOOKALIKE_DIR,
    MASK_DIR,
    DatasetInfo,
    frame_file,
    list_stems,
    read_manifest,
    read_png,
    refuse_evaluation_only,
)
from .letterbox import Letterbox
from .normalise import at_input_size, normalise
from .sampling import EpochSampler, item_seed
from .splits import load_splits, make_splits, save_splits, sweep_of
from .unlabelled import UnlabelledFrames, prepare_unlabelled


def frame_modes(root: Path) -> dict[str, str]:
    """Frame id -> its kind from the manifest (insertion, transverse, composite); empty without one."""
    return {r["id"]: r.get("mode", "") for r in (read_manifest(root) or []) if "id" in r}


class NeedleDataset(Dataset):
    """Frames of one split: ``{"image": 1xHxW float, "mask": 1xHxW float, "id": str, "mode": str,
    "lookalike": 1xHxW float, "lookalike_known": float}``.

    ``mode`` is the frame's kind from the manifest (``insertion``, ``transverse``, ``composite``;
    empty when unknown), so validation can report each kind of frame on its own. ``lookalike`` is the
    frame's ``lookalikes/<id>.png`` (needle-like lines that are not a needle), cropped, resized and
    augmented with the mask; ``lookalike_known`` is 0 (and ``lookalike`` empty) for a frame without one.

    Order: read -> crop to the imaging field (``crop=auto``) -> normalise -> aspect-preserving
    resize -> the normalisation's input-size step (``clahe``) -> augment (train only) -> pad. A key
    ``epoch * len + index`` (see :class:`EpochSampler`) seeds the augmentation of that item.
    """

    def __init__(
        self,
        root: str | Path,
        ids: Sequence[str],
        letterbox: Letterbox,
        augment=None,
        normalisation: str = "minmax",
        seed: int = 0,
        crop: str = "none",
        modes: dict[str, str] | None = None,
    ):
        self.root, self.ids = Path(root), list(ids)
        self.letterbox, self.augment, self.normalisation, self.seed = letterbox, augment, normalisation, int(seed)
        self.crop, self.modes = crop, dict(modes or {})
        self.lookalikes = set(list_stems(self.root / LOOKALIKE_DIR))

    def __len__(self) -> int:
        return len(self.ids)

    def load(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Native-resolution normalised image and boolean mask (the imaging field only with ``crop=auto``)."""
        return self._read(i)[:2]

    def _read(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """:meth:`load` plus the frame's boolean look-alike mask (None where it has no file)."""
        fid = self.ids[i]
        raw = read_png(frame_file(self.root / IMAGE_DIR, fid))
        mask = read_png(frame_file(self.root / MASK_DIR, fid)) > 0
        look = read_png(frame_file(self.root / LOOKALIKE_DIR, fid)) > 0 if fid in self.lookalikes else None
        if self.crop == "auto":
            box = find_imaging_region(raw)
            raw, mask = box.crop(raw), box.crop(mask)
            look = None if look is None else box.crop(look)
        return normalise(raw, self.normalisation), mask, look

    def __getitem__(self, key: int) -> dict[str, Any]:
        epoch, i = divmod(int(key), len(self.ids))
        img, mask, look = self._read(i)
        p = self.letterbox.params(img.shape)
        img = at_input_size(self.letterbox.resize(img, p), self.normalisation)
        mask = self.letterbox.resize(mask.astype(np.float32), p) >= 0.5
        if look is not None:
            look = self.letterbox.resize(look.astype(np.float32), p) >= 0.5
        if self.augment is not None:
            self.augment.set_random_seed(item_seed(self.seed, epoch, i))
            # The look-alike moves with the needle mask: one two-channel mask through the same transforms.
            target = mask.astype(np.uint8) if look is None else np.stack([mask, look], axis=-1).astype(np.uint8)
            out = self.augment(image=img, mask=target)
            img, target = out["image"], out["mask"] > 0
            mask, look = (target, None) if look is None else (target[..., 0], target[..., 1])
        img = self.letterbox.pad(np.ascontiguousarray(img, dtype=np.float32), p)
        mask = self.letterbox.pad(mask.astype(np.float32), p)
        look_px = np.zeros_like(mask) if look is None else self.letterbox.pad(look.astype(np.float32), p)
        return {"image": torch.from_numpy(img)[None], "mask": torch.from_numpy(mask)[None], "id": self.ids[i],
                "mode": self.modes.get(self.ids[i], ""), "lookalike": torch.from_numpy(look_px)[None],
                "lookalike_known": torch.tensor(float(look is not None))}


class MixedDataset(Dataset):
    """The training split plus extra folders, each a set share of every epoch's frames.

    With ``n`` split frames and shares ``s_j`` (sum < 1), extra folder ``j`` adds
    ``round(s_j * n / (1 - sum s))`` draws per epoch; a folder smaller than that is cycled, so every
    frame of it is drawn equally often and each draw has its own augmentation seed.
    A ``mined`` folder (hard negatives) draws its frames with replacement in proportion to
    :attr:`weights` (uniform until :class:`advseg.training.callbacks.HardNegativeMining` sets them
    from the model's marked area); the weights sit in shared memory, so persistent data-loader
    workers see each epoch's update. Keys are ``epoch * len + index`` as for :class:`NeedleDataset`.
    """

    def __init__(self, main: NeedleDataset, extras: Sequence[tuple[NeedleDataset, float]],
                 mined: Sequence[bool] | None = None, seed: int = 0):
        self.main, self.extras = main, [ds for ds, _ in extras]
        rest = 1.0 - sum(share for _, share in extras)
        self.draws = [max(1, round(share * len(main) / rest)) for _, share in extras]
        self.ids = list(main.ids)
        self.seed = int(seed)
        self.weights = [torch.ones(len(ds), dtype=torch.float64).share_memory_() if m else None
                        for ds, m in zip(self.extras, mined or [False] * len(self.extras))]
        self._orders: dict[tuple[int, int], np.ndarray] = {}

    def __len__(self) -> int:
        return len(self.main) + sum(self.draws)

    def load(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        if i < len(self.main):
            return self.main.load(i)
        j, slot, _ = self._locate(i)
        return self.extras[j].load(slot % len(self.extras[j]))

    def _locate(self, i: int) -> tuple[int, int, int]:
        """The extra folder of index ``i`` (past the split's frames), the slot within its draws, and its draws."""
        i -= len(self.main)
        for j, n in enumerate(self.draws):
            if i < n:
                return j, i, n
            i -= n
        raise IndexError(i)

    def mined_order(self, j: int, epoch: int) -> np.ndarray:
        """The frames of mined folder ``j`` drawn in ``epoch``: weighted, with replacement, seeded by the epoch."""
        key = (j, epoch)
        if key not in self._orders:
            w = self.weights[j].numpy()
            rng = np.random.default_rng([self.seed, 7919, j, epoch])
            self._orders = {key: rng.choice(len(w), size=self.draws[j], p=w / w.sum())}  # one epoch cached
        return self._orders[key]

    def __getitem__(self, key: int) -> dict[str, Any]:
        epoch, i = divmod(int(key), len(self))
        if i < len(self.main):
            return self.main[epoch * len(self.main) + i]
        j, slot, n = self._locate(i)
        ds = self.extras[j]
        if self.weights[j] is not None:  # the frame chosen by weight, a key unique to this draw for its seed
            return ds[(epoch * n + slot) * len(ds) + int(self.mined_order(j, epoch)[slot])]
        return ds[epoch * n + slot]  # the draw number across epochs: cycles the folder, new seed each time


@dataclass(frozen=True)
class MixEntry:
    """One ``data.mix`` folder: its share of every epoch, and whether its draws are mined (hard negatives)."""

    root: Path
    share: float
    mine: bool = False


def parse_mix(mix: Sequence[dict] | None) -> list[MixEntry]:
    """``data.mix`` entries ``{root: DIR, share: S[, mine: true]}``; shares in (0, 1), summing below 1."""
    out = []
    for j, entry in enumerate(mix or []):
        where = f"data.mix[{j}]"
        if not isinstance(entry, dict) or set(entry) - {"root", "share", "mine"} or "root" not in entry:
            raise ValueError(f"{where}={entry!r}: must be {{root: DIR, share: S[, mine: true]}}")
        share = entry.get("share", 0.25)
        if isinstance(share, bool) or not isinstance(share, (int, float)) or not 0 < share < 1:
            raise ValueError(f"{where}.share={share!r}: must be a number between 0 and 1 (exclusive)")
        mine = entry.get("mine", False)
        if not isinstance(mine, bool):
            raise ValueError(f"{where}.mine={mine!r}: must be true or false")
        out.append(MixEntry(Path(entry["root"]), float(share), mine))
    if out and sum(e.share for e in out) >= 1:
        raise ValueError(f"data.mix: shares sum to {sum(e.share for e in out):g}; they must sum below 1 "
                         "(the rest is the training split)")
    return out


def refuse_needles(root: Path, key: str) -> None:
    """Hard-negative mining is for needle-free frames: every mask of ``root`` must be empty."""
    for fid, path in sorted(list_stems(root / MASK_DIR).items()):
        if (read_png(path) > 0).any():
            raise ValueError(f"{key}.mine=true: {path} has a needle; mining oversamples needle-free frames "
                             "(hard negatives) only")


class NeedleDataModule(pl.LightningDataModule):
    """Validated dataset folder, sweep-grouped splits, augmentation and loaders.

    ``splits_file`` re-uses saved splits; otherwise they are made from the seed and written to
    ``splits_out``. A separate ``test_root`` folder, when given, is the test split. ``mix`` adds
    other folders to training only (:class:`MixedDataset`): real needle-free frames, a few labelled
    frames of the user's own recording. ``unlabelled`` (a folder of frames, no masks) adds a second
    training stream for phase 2's output-space adaptation: each training batch is then
    ``{"labelled": batch, "unlabelled": {"image": ...}}``, both streams of equal length per epoch.
    """

    def __init__(
        self,
        root: str | Path,
        image_size: Sequence[int] | None = (256, 256),
        multiple: int = 32,
        batch_size: int = 8,
        num_workers: int = 0,
        val_fraction: float = 0.2,
        test_fraction: float = 0.0,
        n_folds: int | None = None,
        fold: int | None = None,
        seed: int = 0,
        augment: Sequence[dict] | None = None,
        normalisation: str = "minmax",
        splits_file: str | Path | None = None,
        splits_out: str | Path | None = None,
        test_root: str | Path | None = None,
        check: bool = True,
        crop: str = "none",
        epoch_samples: int | None = None,
        mix: Sequence[dict] | None = None,
        unlabelled: str | Path | None = None,
    ):
        super().__init__()
        self.unlabelled = Path(unlabelled) if unlabelled else None
        self.mix = parse_mix(mix)
        if epoch_samples is not None and (isinstance(epoch_samples, bool) or not isinstance(epoch_samples, int)
                                          or epoch_samples < 1):
            raise ValueError(f"data.epoch_samples={epoch_samples!r}: must be null (every training frame each epoch) "
                             "or a whole number of frames >= 1")
        self.epoch_samples = epoch_samples
        self.root = Path(root)
        self.test_root = Path(test_root) if test_root else None
        self.letterbox = Letterbox(tuple(image_size) if image_size else None, multiple)
        self.batch_size, self.num_workers = int(batch_size), int(num_workers)
        self.split_args = dict(val_fraction=val_fraction, test_fraction=test_fraction, seed=seed, n_folds=n_folds, fold=fold)
        self.augment_spec, self.seed, self.normalisation = augment, seed, normalisation
        self.splits_file, self.splits_out, self.check, self.crop = splits_file, splits_out, check, crop
        self.splits: dict[str, list[str]] | None = None
        self.info: DatasetInfo | None = None
        self.datasets: dict[str, NeedleDataset] = {}

    def setup(self, stage: str | None = None) -> None:
        if self.splits is not None:
            return
        roots = [("data.root", self.root), ("data.test_root", self.test_root),
                 *((f"data.mix[{j}].root", e.root) for j, e in enumerate(self.mix))]
        for key, root in roots:
            if root is None:
                continue
            rep = check_dataset(root)
            if self.check:
                rep.raise_if_failed()
            if key != "data.test_root":
                refuse_evaluation_only(root, key, rep.info)
            if key == "data.root":
                self.info = rep.info
        if self.splits_file:
            self.splits = load_splits(self.splits_file)
        else:
            self.splits = make_splits(sweep_of(self.root), **self.split_args)
        if self.splits_out:
            save_splits(self.splits, self.splits_out, {"root": str(self.root), **self.split_args})
        aug = build_augmentation(self.augment_spec, seed=self.seed)
        modes = {r: frame_modes(r) for r in filter(None, (self.root, self.test_root, *(e.root for e in self.mix)))}
        mk = lambda root, ids, a=None: NeedleDataset(root, ids, self.letterbox, a, self.normalisation, self.seed,
                                                     self.crop, modes[root])  # noqa: E731
        train = mk(self.root, self.splits["train"], aug)
        if self.mix:
            empty = [f"data.mix[{j}].root={e.root}" for j, e in enumerate(self.mix) if not list_stems(e.root / IMAGE_DIR)]
            if empty:
                raise ValueError(f"{empty[0]}: holds no frames to mix into training")
            for j, e in enumerate(self.mix):
                if e.mine:
                    refuse_needles(e.root, f"data.mix[{j}]")
            train = MixedDataset(train, [(mk(e.root, sorted(list_stems(e.root / IMAGE_DIR)), aug), e.share)
                                         for e in self.mix], mined=[e.mine for e in self.mix], seed=self.seed)
        self.datasets = {
            "train": train,
            "val": mk(self.root, self.splits["val"]),
        }
        if self.unlabelled is not None:
            frames = prepare_unlabelled(self.unlabelled, self.letterbox, self.crop, self.normalisation, "data.unlabelled")
            self.datasets["unlabelled"] = UnlabelledFrames(frames, aug, self.seed)
        if self.test_root is not None:
            self.datasets["test"] = mk(self.test_root, sorted(list_stems(self.test_root / IMAGE_DIR)))
        else:
            self.datasets["test"] = mk(self.root, self.splits["test"])

    @property
    def pixel_spacing_mm(self) -> tuple[float, float]:
        return self.info.pixel_spacing_mm if self.info else (1.0, 1.0)

    def _loader(self, split: str, shuffle: bool, samples: int | None = None, seed: int | None = None) -> DataLoader:
        ds = self.datasets[split]
        samples = self.epoch_samples if split == "train" else samples
        sampler = EpochSampler(len(ds), self.seed if seed is None else seed, shuffle, samples)
        # A last training batch of one breaks BatchNorm in training mode (e.g. DeepLabV3+'s pooling branch).
        drop_last = split in ("train", "unlabelled") and len(sampler) > 1 and len(sampler) % self.batch_size == 1
        # An evaluation loader draws its workers' base seed from a generator of its own: from the global one, each
        # validation pass moved the random numbers training uses next (so validating less often changed the model).
        private = None if split in ("train", "unlabelled") else torch.Generator().manual_seed(int(sampler.seed))
        return DataLoader(
            ds,
            batch_size=self.batch_size,
            sampler=sampler,
            num_workers=self.num_workers,
            persistent_workers=self.num_workers > 0,
            drop_last=drop_last,
            generator=private,
        )

    def check_resize(self, max_frames: int = 64, max_lost: float = 0.2) -> float:
        """Share of sampled training masks that the resize to ``image_size`` empties: warn, refuse past ``max_lost``."""
        ds = self.datasets.get("train")
        if ds is None or not len(ds):
            return 0.0
        idx = np.unique(np.linspace(0, len(ds) - 1, min(max_frames, len(ds))).astype(int))
        had = lost = 0
        for i in idx:
            _, mask = ds.load(int(i))
            if mask.any():
                had += 1
                p = self.letterbox.params(mask.shape)
                lost += not (self.letterbox.resize(mask.astype(np.float32), p) >= 0.5).any()
        share = lost / had if had else 0.0
        if share > max_lost:
            raise ValueError(f"data.image_size={list(self.letterbox.size) if self.letterbox.size else None}: the resize "
                             f"removes the whole needle mask in {lost} of {had} sampled training frames of {self.root}; "
                             f"use a larger image_size")
        if lost:
            import warnings

            warnings.warn(f"data.image_size: the resize removes the needle mask in {lost} of {had} sampled training "
                          f"frames of {self.root}", stacklevel=2)
        return share

    def train_dataloader(self) -> DataLoader | dict[str, DataLoader]:
        main = self._loader("train", shuffle=True)
        if "unlabelled" not in self.datasets:
            return main
        # As many unlabelled draws as labelled ones, so both streams end together every epoch.
        target = self._loader("unlabelled", shuffle=True, samples=len(main.sampler), seed=self.seed + 1)
        return {"labelled": main, "unlabelled": target}

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", shuffle=False)

    def test_dataloader(self) -> DataLoader:
        return self._loader("test", shuffle=False)
