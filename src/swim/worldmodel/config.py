"""Configs of the world model W (architecture) and of its training (optimiser, data, schedule)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal, Mapping

from swim.config import Config
from swim.nn.precision import ALIASES as PRECISION_ALIASES, CHOOSE, PRECISIONS, Precision


@dataclass(frozen=True)
class WorldModelConfig(Config):
    """Architecture of W. Defaults are the paper's RSSM at the CPU image size (64x64, Dreamer conv pair).

    The ``paper`` preset switches to the NVAE-style pair at 128x128 as in the paper's appendix.
    """

    PRESETS: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        "debug": dict(image_size=16, deter=24, stoch=6, hidden=24, reward_hidden=16, conv_depth=4,
                      nvae_channels=(4, 8), embed=32),
        "quick": dict(image_size=64, deter=200, stoch=30, hidden=200, reward_hidden=200, conv_depth=16),
        "paper": dict(encoder="nvae", image_size=128),
    }
    LEGACY: ClassVar[Mapping[str, Any]] = {"reward_goal": False}  # saved before the field: a head of f_t alone

    image_size: int = 64
    encoder: Literal["conv", "nvae"] = "conv"
    conv_depth: int = 32  # channels of the first conv layer, doubled per layer (Dreamer)
    nvae_channels: tuple[int, ...] = (32, 64, 128, 256)  # one stride-2 stage per entry, one cell per stage
    embed: int = 1024  # NVAE encoder output size (the conv encoder's is fixed by its last layer)
    deter: int = 600
    stoch: int = 50
    stoch_kind: Literal["gaussian", "discrete"] = "gaussian"
    classes: int = 32  # discrete option: stoch categoricals of `classes` each (feature uses stoch*classes)
    hidden: int = 600  # RSSM MLP width (prior/posterior heads, input projection)
    min_std: float = 0.1
    gru_norm: bool = True  # LayerNorm inside the fused GRU (DreamerV2)
    reward_hidden: int = 400
    reward_layers: int = 2
    # the reward head sees the goal's stochastic feature beside f_t: tasks that share a scene (the play kitchen's
    # three) label the same frames with different goal distances, which a head of f_t alone can only average
    reward_goal: bool = True
    # Affine normalisation of the 9 action entries before they enter the RSSM, (a - offset) / scale:
    # depth (m) is centred near a table distance, Cartesian deltas are scaled by their collection std.
    action_offset: tuple[float, ...] = (0.0, 0.0, 0.0, 0.5, 0.5, 0.8, 0.0, 0.0, 0.0)
    action_scale: tuple[float, ...] = (1.0, 1.0, 1.0, 0.5, 0.5, 0.5, 0.05, 0.05, 0.05)
    # Fourier features of an affordance action's pixel, sin/cos(2^k pi u) and of v for k < action_fourier, appended
    # to the action the RSSM sees (0 = none, the paper): a linear action layer cannot place a grasp finer than
    # the image's coarse structure from two raw numbers
    action_fourier: int = 0

    def validate(self) -> None:
        self.check(self.image_size >= 8 and self.image_size & (self.image_size - 1) == 0, "image_size",
                   "must be a power of two >= 8 (16, 32, 64, 128)")
        self.check(self.encoder in ("conv", "nvae"), "encoder", "choose conv or nvae")
        self.check(self.stoch_kind in ("gaussian", "discrete"), "stoch_kind", "choose gaussian or discrete")
        for name in ("conv_depth", "embed", "deter", "stoch", "hidden", "reward_hidden", "classes"):
            self.check(getattr(self, name) > 0, name, "must be positive")
        self.check(self.reward_layers >= 1, "reward_layers", "must be >= 1")
        self.check(self.min_std > 0, "min_std", "must be positive")
        self.check(len(self.nvae_channels) >= 1 and all(c > 0 for c in self.nvae_channels), "nvae_channels",
                   "give one positive channel count per stage, e.g. 32,64,128,256")
        self.check(self.image_size // 2 ** len(self.nvae_channels) >= 2, "nvae_channels",
                   f"too many stages for image_size {self.image_size}: the last map must be >= 2x2")
        self.check(len(self.action_offset) == 9, "action_offset", "give 9 values, one per action entry")
        self.check(len(self.action_scale) == 9 and all(s > 0 for s in self.action_scale), "action_scale",
                   "give 9 positive values, one per action entry")
        self.check(0 <= self.action_fourier <= 12, "action_fourier", "must lie in 0..12 (frequencies per pixel axis)")

    @property
    def reward_input_size(self) -> int:
        """Width of the reward head's input: f_t, and the goal's stochastic part when ``reward_goal``."""
        return self.feature_size + (self.stoch_size if self.reward_goal else 0)

    @property
    def stoch_size(self) -> int:
        """Width of the stochastic part of the feature."""
        return self.stoch * self.classes if self.stoch_kind == "discrete" else self.stoch

    @property
    def feature_size(self) -> int:
        """Width of f = [deter, stoch] (650 for the paper)."""
        return self.deter + self.stoch_size

    @property
    def action_features(self) -> int:
        """Width of the action vector the RSSM sees: the 9 entries plus the pixel's Fourier features."""
        return 9 + 4 * self.action_fourier

    @property
    def conv_layers(self) -> int:
        """Stride-2 layers of the conv pair: down to a 4x4 map."""
        return max(1, (self.image_size // 4).bit_length() - 1)


@dataclass(frozen=True)
class TrainConfig(Config):
    """Optimisation, loss scales, data sampling and schedule (paper: 100 batches per iteration)."""

    PRESETS: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        "debug": dict(batch_size=4, iterations=2, batches_per_iteration=3, seq_len=4, checkpoint_every=1, log_every=1, free_nats=0.0,
                      pictures=False, precision="float32"),
        "quick": dict(batch_size=16, iterations=6, batches_per_iteration=25, seq_len=10),
        # the paper's batch of 80 x 10 frames at 128 px needs more than 24 GiB at once on a CPU: auto splits it where
        # it does not fit (a GPU of 24 GiB or more takes it whole)
        "paper": dict(batch_size=80, iterations=6000, micro_batch=-1),
    }
    ALIASES: ClassVar[Mapping[str, Mapping[str, str]]] = {"precision": PRECISION_ALIASES, "micro_batch": {"auto": "-1"}}

    lr: float = 3e-4
    eps: float = 1e-5
    grad_clip: float = 100.0
    kl_balance: float = 0.8  # weight of the prior's side of the KL (DreamerV2)
    free_nats: float = 1.0  # per-step floor of the KL
    kl_scale: float = 1.0
    image_scale: float = 1.0
    reward_scale: float = 1.0
    # open-loop terms: the prior rolled from the first frame's posterior through all the sequence's actions,
    # as the planner imagines, is held to the later posteriors (KL, the later frames' side only) and to the
    # reward labels (PlaNet's latent overshooting, from the first frame); 0 = off (the paper's ELBO)
    open_loop_scale: float = 0.0
    batch_size: int = 16  # global batch (split across DDP ranks)
    #: sequences per forward and backward pass (0: a process's whole share of the batch at once): the optimiser still
    #: steps once per batch, on the gradient accumulated over its micro-batches, which equals the whole batch's.
    #: ``auto`` (stored as -1): the whole share where it fits the device's memory, else the most that do
    #: (swim.worldmodel.train.auto_micro_batch)
    micro_batch: int = 0
    seq_len: int = 10  # frames per sequence; longer episodes are cut in random windows
    iterations: int = 100
    batches_per_iteration: int = 100
    checkpoint_every: int = 1  # iterations
    seed: int = 0
    precision: Precision = "auto"  # autocast of the conv encoder / decoder (auto: bf16 where it is fast, swim.nn.precision)
    clip_depth_range: tuple[float, float] = (0.3, 1.2)  # m; depth of human-clip actions is sampled here
    pictures: bool = True  # PNG grids of reconstructions and rollouts at each checkpoint
    log_every: int = 10  # steps per metrics line (means over the window)
    device: str = "auto"  # auto = this process's CUDA device if any, else cpu

    def validate(self) -> None:
        for name in ("lr", "eps", "grad_clip", "batch_size", "iterations", "batches_per_iteration", "checkpoint_every",
                     "log_every"):
            self.check(getattr(self, name) > 0, name, "must be positive")
        self.check(0.0 <= self.kl_balance <= 1.0, "kl_balance", "must lie in 0..1")
        self.check(self.free_nats >= 0, "free_nats", "must be >= 0")
        self.check(self.open_loop_scale >= 0, "open_loop_scale", "must be >= 0")
        self.check(self.seq_len >= 2, "seq_len", "must be >= 2 frames")
        self.check(self.micro_batch >= -1, "micro_batch", "must be >= 0 (0: the whole batch in one pass) or auto")
        self.check(self.precision in PRECISIONS, "precision", CHOOSE)
        lo, hi = self.clip_depth_range
        self.check(0 < lo < hi, "clip_depth_range", "expected 0 < low < high (metres)")


@dataclass(frozen=True)
class WorldModelJobConfig(Config):
    """What `swim worldmodel pretrain/finetune` runs: the model and its training."""

    model: WorldModelConfig = WorldModelConfig()
    train: TrainConfig = TrainConfig()
