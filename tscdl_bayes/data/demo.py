"""Demonstrations: the one in-memory form every loader produces and every model consumes.

A :class:`Demonstration` holds one trajectory: kinematics k(t) (T x k), visual features z(t) (T x v), per-frame
manual labels, a video path, a sampling rate and a skill level or weight (paper Section IV-D). A :class:`DemoSet`
holds several with their shared column names. Both validate on construction, so a model never sees ragged, non-finite
or too-short data. Frames are 0-based in memory and 1-based in every file a user reads or writes.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tscdl_bayes.errors import InputError

__all__ = ["Demonstration", "DemoSet", "SKILL_WEIGHTS", "normalise_skill", "MIN_FRAMES"]

#: Pruning weights by skill level, as the paper sets them (Section V-C.3: expert 5, intermediate 2, novice 1).
SKILL_WEIGHTS = {"expert": 5.0, "intermediate": 2.0, "novice": 1.0}
_SKILL_ALIASES = {"e": "expert", "i": "intermediate", "n": "novice"}

#: The paper's window length (Section IV-C); a demo must have at least this many frames.
MIN_FRAMES = 3


def normalise_skill(value: str | None, where: str | Path | None = None) -> str | None:
    """Map ``expert|intermediate|novice`` or ``E|I|N`` (any case) to the long name; ``None``/empty stays ``None``."""
    if value is None:
        return None
    text = str(value).strip().lower()
    if not text:
        return None
    text = _SKILL_ALIASES.get(text, text)
    if text not in SKILL_WEIGHTS:
        raise InputError(
            where,
            f"unknown skill level {value!r}",
            "use expert, intermediate or novice (or E, I, N)",
        )
    return text


def _as_matrix(values, name: str, where: str) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise InputError(where, f"{name} must be a 2-d array (frames x columns), got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise InputError(
            where,
            f"{name} has a non-finite value ({arr[row, col]}) at frame {row + 1}, column {col + 1}",
            "remove or interpolate NaN/inf values",
        )
    return np.ascontiguousarray(arr)


@dataclass(eq=False)
class Demonstration:
    """One demonstration d_i (paper Section III-A).

    Parameters
    ----------
    id : str
        Unique name (the file stem in a demo folder, e.g. ``Suturing_B001``).
    kinematics : (T, k) array or None
        Robot kinematics k(t); ``None`` for video-only demos (the paper's human demonstrations).
    columns : sequence of str
        Names of the kinematic columns (length k).
    features : (T, v) array or None
        Visual features z(t), precomputed or extracted from the video.
    labels : sequence of str or None, length T
        Manual per-frame labels; ``None`` entries are unlabelled frames (excluded from label metrics).
    video : path or None
        The demo's video; frame ``video_offset + i * video_stride`` shows row i.
    rate_hz : float
        Sampling rate after any resampling.
    skill : str or None
        ``expert``, ``intermediate`` or ``novice`` (``E``/``I``/``N`` accepted).
    weight : float or None
        Explicit pruning weight w_i >= 0; overrides the skill weight.
    n_frames : int or None
        Length T; needed only when the demo has neither kinematics nor features (video-only).
    source : str or None
        Where it came from (used in error messages).
    min_frames : int
        Shortest allowed demo (the window length).
    """

    id: str
    kinematics: np.ndarray | None = None
    columns: tuple[str, ...] = ()
    features: np.ndarray | None = None
    labels: np.ndarray | None = None
    video: Path | None = None
    rate_hz: float = 10.0
    skill: str | None = None
    weight: float | None = None
    n_frames: int | None = None
    source: str | None = None
    video_stride: int = 1
    video_offset: int = 0
    min_frames: int = field(default=MIN_FRAMES, repr=False)

    def __post_init__(self) -> None:
        where = self.source or f"demo {self.id}"
        self.id = str(self.id)
        if not self.id:
            raise InputError(where, "a demonstration needs a non-empty id")
        lengths: dict[str, int] = {}
        if self.kinematics is not None:
            self.kinematics = _as_matrix(self.kinematics, "kinematics", where)
            lengths["kinematics"] = self.kinematics.shape[0]
            self.columns = tuple(str(c) for c in self.columns) or tuple(
                f"k{j + 1}" for j in range(self.kinematics.shape[1])
            )
            if len(self.columns) != self.kinematics.shape[1]:
                raise InputError(
                    where,
                    f"{len(self.columns)} column names for {self.kinematics.shape[1]} kinematic columns",
                    "give one name per column",
                )
        else:
            self.columns = ()
        if self.features is not None:
            self.features = _as_matrix(self.features, "visual features", where)
            lengths["features"] = self.features.shape[0]
        if self.n_frames is not None:
            lengths["video"] = int(self.n_frames)
        if not lengths:
            raise InputError(
                where, "the demo has no kinematics, features or video", "give it at least one of the three"
            )
        if len(set(lengths.values())) > 1:
            detail = ", ".join(f"{k} {v}" for k, v in lengths.items())
            raise InputError(where, f"frame counts disagree ({detail})", "make them describe the same frames")
        self.n_frames = next(iter(lengths.values()))
        if self.n_frames < self.min_frames:
            raise InputError(
                where,
                f"has {self.n_frames} frames, fewer than the window length {self.min_frames}",
                "drop this demo or use a shorter window",
            )
        if self.labels is not None:
            labels = np.array([None if lab is None or lab == "" else str(lab) for lab in self.labels], dtype=object)
            if len(labels) != self.n_frames:
                raise InputError(where, f"{len(labels)} labels for {self.n_frames} frames", "label every frame or none")
            self.labels = labels
        self.skill = normalise_skill(self.skill, where)
        if self.weight is not None:
            self.weight = float(self.weight)
            if not np.isfinite(self.weight) or self.weight < 0:
                raise InputError(where, f"weight {self.weight} is not a finite number >= 0", "fix the weight")
        if self.video is not None:
            self.video = Path(self.video)
        if self.rate_hz <= 0:
            raise InputError(where, f"sampling rate {self.rate_hz} Hz is not positive")

    # -- derived facts -------------------------------------------------------------------------------------------
    @property
    def has_kinematics(self) -> bool:
        return self.kinematics is not None

    @property
    def has_features(self) -> bool:
        return self.features is not None

    @property
    def n_visual(self) -> int:
        return 0 if self.features is None else self.features.shape[1]

    @property
    def is_labelled(self) -> bool:
        return self.labels is not None and any(lab is not None for lab in self.labels)

    def label_boundaries(self) -> np.ndarray:
        """0-based frames t whose label differs from frame t+1's (both labelled): the manual transitions
        (:func:`tscdl_bayes.metrics.label_boundaries`)."""
        from tscdl_bayes.metrics import label_boundaries

        return np.zeros(0, dtype=int) if self.labels is None else label_boundaries(self.labels)

    def pruning_weight(self) -> float:
        """w_i: the explicit weight, else the paper's skill weight, else 1."""
        if self.weight is not None:
            return self.weight
        if self.skill is not None:
            return SKILL_WEIGHTS[self.skill]
        return 1.0


class DemoSet(Sequence[Demonstration]):
    """Several demonstrations with shared kinematic columns and visual-feature width.

    Validates that ids are unique and that every demo with kinematics has the same columns, and every demo with
    features the same width, so their states can be stacked (Algorithm 1, steps 1-6).
    """

    def __init__(self, demos: Iterable[Demonstration], root: str | Path | None = None, fmt: str = "memory"):
        self._demos = list(demos)
        self.root = None if root is None else Path(root)
        self.format = fmt
        where = self.root or "demonstrations"
        if not self._demos:
            raise InputError(where, "no demonstrations found", "check the path")
        seen: dict[str, Demonstration] = {}
        for d in self._demos:
            if d.id in seen:
                raise InputError(
                    d.source or where,
                    f"duplicate demo id {d.id!r} (also {seen[d.id].source or 'given earlier'})",
                    "give every demo a unique id",
                )
            seen[d.id] = d
        kin = [d for d in self._demos if d.has_kinematics]
        if kin:
            ref = kin[0]
            for d in kin[1:]:
                if d.columns != ref.columns:
                    raise InputError(
                        d.source or d.id,
                        f"kinematic columns {list(d.columns)[:6]}... differ from {ref.id}'s {list(ref.columns)[:6]}...",
                        "give every demo the same columns in the same order",
                    )
        feat = [d for d in self._demos if d.has_features]
        if feat:
            widths = {d.n_visual for d in feat}
            if len(widths) > 1:
                bad = [d.id for d in feat if d.n_visual != feat[0].n_visual]
                raise InputError(
                    bad[0], f"visual features have widths {sorted(widths)} across demos", "extract them the same way"
                )

    # -- sequence protocol -----------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._demos)

    def __getitem__(self, i):  # type: ignore[override]
        if isinstance(i, str):
            for d in self._demos:
                if d.id == i:
                    return d
            raise KeyError(i)
        if isinstance(i, slice):
            return DemoSet(self._demos[i], self.root, self.format)
        return self._demos[i]

    def __iter__(self) -> Iterator[Demonstration]:
        return iter(self._demos)

    def __repr__(self) -> str:
        return f"DemoSet({len(self)} demos, {self.n_frames.sum()} frames, columns={len(self.columns)}, visual={self.n_visual})"

    # -- shared facts -------------------------------------------------------------------------------------------
    @property
    def ids(self) -> list[str]:
        return [d.id for d in self._demos]

    @property
    def columns(self) -> tuple[str, ...]:
        for d in self._demos:
            if d.has_kinematics:
                return d.columns
        return ()

    @property
    def n_visual(self) -> int:
        for d in self._demos:
            if d.has_features:
                return d.n_visual
        return 0

    @property
    def n_frames(self) -> np.ndarray:
        return np.array([d.n_frames for d in self._demos], dtype=int)

    def weights(self, scheme: str = "auto") -> np.ndarray:
        """Normalised pruning weights w_hat_i = w_i / sum_j w_j (paper Section IV-D).

        ``auto``: explicit weight, else skill weight, else 1. ``equal``: all 1. ``skill``: skill weights (1 when
        unknown). ``duration``: 1 / T_i (the camera-ready paper and the authors' released code weigh demos by their
        inverse duration instead of their skill).
        """
        if scheme == "auto":
            w = np.array([d.pruning_weight() for d in self._demos], dtype=float)
        elif scheme == "equal":
            w = np.ones(len(self))
        elif scheme == "skill":
            w = np.array([SKILL_WEIGHTS.get(d.skill or "", 1.0) for d in self._demos], dtype=float)
        elif scheme == "duration":
            w = 1.0 / self.n_frames.astype(float)
        else:
            raise InputError("weights", f"unknown weighting scheme {scheme!r}", "use auto, equal, skill or duration")
        total = w.sum()
        if total <= 0:
            raise InputError(self.root or "weights", "all demo weights are zero", "give at least one demo a weight > 0")
        return w / total

    def without(self, index: int) -> "DemoSet":
        """The set with demo ``index`` left out (the jackknife, paper Section IV-B)."""
        return DemoSet([d for j, d in enumerate(self._demos) if j != index], self.root, self.format)

    def select(self, ids: Sequence[str]) -> "DemoSet":
        wanted = list(ids)
        return DemoSet([self[i] for i in wanted], self.root, self.format)

    def require(self, modality: str) -> None:
        """Raise an InputError naming the demos that lack what ``modality`` (K, Z or K+Z) needs."""
        need_k = "K" in modality
        need_z = "Z" in modality
        missing_k = [d.id for d in self._demos if need_k and not d.has_kinematics]
        if missing_k:
            raise InputError(
                self.root or "modality",
                f"modality {modality} needs kinematics, which {len(missing_k)} demo(s) lack: {', '.join(missing_k[:8])}",
                "use --modality Z for video-only demos",
            )
        missing_z = [d.id for d in self._demos if need_z and not d.has_features]
        if missing_z:
            raise InputError(
                self.root or "modality",
                f"modality {modality} needs visual features, which {len(missing_z)} demo(s) lack: "
                f"{', '.join(missing_z[:8])}",
                "put features/<id>.npy in the demo folder, or use --modality K",
            )
