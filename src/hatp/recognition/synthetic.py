"""Synthetic skeletons of the reference cell's gestures (paper Table II) and of unrelated movements.

The paper's own recordings are not public, so the shipped model learns from this generator. It is a
kinematic puppet in the ``coco19`` layout (metres, y up, camera looking along +z): arm poses come
from wrist targets solved with two-bone inverse kinematics, legs from a gait cycle, the torso leans.
Subjects differ in height and proportions, tempo, amplitude, facing, handedness, sensor noise and
occlusions (missing joints are NaN, as a pose estimator would report them).

Classes: ``Detection`` (clap with stretched arms above the head), ``Inspection`` (raise one
stretched arm), ``Transport`` (walk holding one side of a ply), ``Draping`` (lean over the mould and
smooth the ply), ``DrapeNext`` (right arm bent 90 degrees, upper arm horizontal), ``TakePicture``
(point at a spot) and ``unknown`` (walking, standing, reaching).

Everything made here is synthetic and named so: the dataset, the model trained on it and the
recorded example stream.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hatp.errors import Issue, ModelError
from hatp.recognition.data import FloatArray, SkeletonDataset
from hatp.recognition.layouts import COCO19
from hatp.recognition.stream import Recording

GESTURES = ("Detection", "Inspection", "Transport", "Draping", "DrapeNext", "TakePicture")
UNKNOWN = "unknown"
UNKNOWN_MOTIONS = ("walking", "standing", "reaching")
CLASS_NAMES = (*GESTURES, UNKNOWN)
# Activities go on for a while; a window anywhere inside them shows the class.
ACTIVITIES = ("Transport", "Draping", "walking", "standing")

Array = NDArray[np.float64]
Vec = tuple[float, float, float]


@dataclass(frozen=True)
class Subject:
    """One synthetic performer.

    Attributes:
        id: Subject id (the unit of leave-subjects-out splits).
        height: Body height, metres.
        shoulders: Shoulder breadth relative to the average build.
        arms: Arm length relative to the average build.
        legs: Leg length relative to the average build.
        tempo: Speed of movements (above 1 is faster).
        amplitude: How far gestures go from the rest pose (1 = as specified).
        noise: Standard deviation of per-frame keypoint noise, metres.
        occlusion: Chance that a sequence has an occluded joint stretch.
        left_handed: One-arm gestures (except DrapeNext) mostly with the left arm.
        facing: Mean body yaw relative to facing the camera, radians.
    """

    id: int
    height: float
    shoulders: float
    arms: float
    legs: float
    tempo: float
    amplitude: float
    noise: float
    occlusion: float
    left_handed: bool
    facing: float

    @classmethod
    def sample(cls, subject_id: int, rng: np.random.Generator) -> Subject:
        """A random performer."""
        return cls(
            id=subject_id,
            height=float(rng.uniform(1.55, 1.95)),
            shoulders=float(rng.uniform(0.88, 1.12)),
            arms=float(rng.uniform(0.92, 1.08)),
            legs=float(rng.uniform(0.93, 1.07)),
            tempo=float(rng.uniform(0.75, 1.3)),
            amplitude=float(rng.uniform(0.85, 1.1)),
            noise=float(rng.uniform(0.004, 0.02)),
            occlusion=float(rng.uniform(0.1, 0.4)),
            left_handed=bool(rng.random() < 0.2),
            facing=float(rng.uniform(-0.6, 0.6)),
        )


@dataclass(frozen=True)
class _Body:
    """Segment lengths (metres) of a subject."""

    upper_arm: float
    forearm: float
    shoulder_half: float
    hip_half: float
    torso: float
    thigh: float
    shin: float
    ankle: float
    height: float

    @classmethod
    def of(cls, s: Subject) -> _Body:
        h = s.height
        return cls(
            upper_arm=0.186 * h * s.arms,
            forearm=0.146 * h * s.arms,
            shoulder_half=0.115 * h * s.shoulders,
            hip_half=0.055 * h,
            torso=0.30 * h,
            thigh=0.245 * h * s.legs,
            shin=0.246 * h * s.legs,
            ankle=0.04 * h,
            height=h,
        )

    @property
    def arm(self) -> float:
        return self.upper_arm + self.forearm


@dataclass(frozen=True)
class _Track:
    """A movement as per-frame controls of the puppet (torso frame, metres, radians)."""

    wrist_r: Array  # (T, 3) right wrist relative to the right shoulder
    wrist_l: Array
    pole_r: Array  # (T, 3) direction the right elbow bends towards
    pole_l: Array
    lean: Array  # (T,) forward lean of the torso
    gait: Array  # (T,) walking amplitude 0..1
    phase: Array  # (T,) gait phase
    velocity: Array  # (T, 3) root velocity in the body frame, m/s
    turn: Array  # (T,) yaw rate, rad/s

    def __len__(self) -> int:
        return len(self.lean)

    @staticmethod
    def concat(tracks: Sequence[_Track]) -> _Track:
        phase_offset = 0.0
        parts = []
        for tr in tracks:
            # Continue the gait cycle where the previous movement left it, so legs do not jump.
            parts.append(replace(tr, phase=tr.phase + phase_offset))
            phase_offset += float(tr.phase[-1]) if len(tr) else 0.0
        return _Track(
            **{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(_Track)}
        )


def _keys(t: Array, times: ArrayLike, values: ArrayLike) -> Array:
    """Smooth (smoothstep) interpolation through keyframes; ``values`` is (K, D)."""
    ts = np.asarray(times, dtype=float)
    vs = np.asarray(values, dtype=float)
    i = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 2)
    u = np.clip((t - ts[i]) / np.maximum(ts[i + 1] - ts[i], 1e-9), 0.0, 1.0)
    s = u * u * (3 - 2 * u)
    out: Array = vs[i] + (vs[i + 1] - vs[i]) * s[:, None]
    return out


class _Puppet:
    """Turns movement descriptions into tracks for one subject and one performance."""

    def __init__(self, subject: Subject, rng: np.random.Generator, fps: float) -> None:
        self.s = subject
        self.body = _Body.of(subject)
        self.rng = rng
        self.fps = fps
        self.tempo = subject.tempo * float(rng.uniform(0.88, 1.12))
        self.amp = subject.amplitude * float(rng.uniform(0.92, 1.08))

    # arm poses are written (out, up, forward) in arm lengths, out = away from the body
    REST: Vec = (0.06, -0.96, 0.08)
    POLE_DOWN: Vec = (0.2, 0.0, -1.0)

    def frames(self, seconds: float) -> Array:
        n = max(2, round(seconds / self.tempo * self.fps))
        out: Array = np.arange(n) / self.fps * self.tempo  # nominal (tempo-free) time
        return out

    def arm(self, side: str, keys: Array) -> Array:
        """(T, 3) arm-length units -> metres in the torso frame, amplitude applied."""
        # Amplitude blends the direction from rest, but keeps the reach: a stretched arm stays
        # stretched when a subject raises it less far.
        rest = np.asarray(self.REST)
        blend = rest + self.amp * (keys - rest)
        reach = np.linalg.norm(rest) + self.amp * (
            np.linalg.norm(keys, axis=1, keepdims=True) - np.linalg.norm(rest)
        )
        k = blend / np.maximum(np.linalg.norm(blend, axis=1, keepdims=True), 1e-9) * reach
        sign = -1.0 if side == "r" else 1.0
        out: Array = np.stack([sign * k[:, 0], k[:, 1], k[:, 2]], axis=1) * self.body.arm
        return out

    def pole(self, side: str, keys: Array) -> Array:
        sign = -1.0 if side == "r" else 1.0
        out: Array = np.stack([sign * keys[:, 0], keys[:, 1], keys[:, 2]], axis=1)
        return out

    def still(self, t: Array) -> _Track:
        """Rest pose for ``t``, with nothing moving (callers overwrite what moves)."""
        n = len(t)
        rest = np.tile(self.REST, (n, 1))
        pole = np.tile(self.POLE_DOWN, (n, 1))
        return _Track(
            wrist_r=self.arm("r", rest),
            wrist_l=self.arm("l", rest),
            pole_r=self.pole("r", pole),
            pole_l=self.pole("l", pole),
            lean=np.full(n, 0.03),
            gait=np.zeros(n),
            phase=np.zeros(n),
            velocity=np.zeros((n, 3)),
            turn=np.zeros(n),
        )

    def with_arms(
        self,
        tr: _Track,
        t: Array,
        times: Sequence[float],
        right: ArrayLike | None = None,
        left: ArrayLike | None = None,
        pole_r: ArrayLike | None = None,
        pole_l: ArrayLike | None = None,
    ) -> _Track:
        upd: dict[str, Array] = {}
        if right is not None:
            upd["wrist_r"] = self.arm("r", _keys(t, times, right))
        if left is not None:
            upd["wrist_l"] = self.arm("l", _keys(t, times, left))
        if pole_r is not None:
            upd["pole_r"] = self.pole("r", _keys(t, times, pole_r))
        if pole_l is not None:
            upd["pole_l"] = self.pole("l", _keys(t, times, pole_l))
        return replace(tr, **upd)

    def one_arm_side(self) -> str:
        main = "l" if self.s.left_handed else "r"
        other = "r" if main == "l" else "l"
        return main if self.rng.random() < 0.8 else other

    def jitter(self, scale: float = 0.04) -> Vec:
        a, b, c = self.rng.normal(0.0, scale, 3)
        return (float(a), float(b), float(c))

    # --- the cell's gestures ---

    def detection(self) -> _Track:
        claps = int(self.rng.integers(2, 4))
        rise, half, lower = 0.55, 0.2, 0.5
        times = [0.0, rise]
        apart: Vec = (0.4, 0.82, 0.12)
        mid = -self.body.shoulder_half / self.body.arm + 0.03
        together: Vec = (mid, 0.93, 0.18)
        poses: list[Vec] = [self.REST, apart]
        for _ in range(claps):
            times += [times[-1] + half, times[-1] + 2 * half]
            poses += [together, apart]
        times.append(times[-1] + lower)
        poses.append(self.REST)
        t = self.frames(times[-1])
        pole: list[Vec] = [(1.0, 0.1, -0.2)] * len(times)
        return self.with_arms(self.still(t), t, times, poses, poses, pole, pole)

    def raised_arm(self, pose: Vec, pole: Vec, side: str) -> _Track:
        hold = float(self.rng.uniform(0.6, 1.0))
        times = [0.0, 0.55, 0.55 + hold, 1.1 + hold]
        t = self.frames(times[-1])
        poses = [self.REST, pose, pose, self.REST]
        poles = [self.POLE_DOWN, pole, pole, self.POLE_DOWN]
        if side == "r":
            return self.with_arms(self.still(t), t, times, right=poses, pole_r=poles)
        return self.with_arms(self.still(t), t, times, left=poses, pole_l=poles)

    def inspection(self) -> _Track:
        j = self.jitter(0.05)
        return self.raised_arm(
            (0.1 + j[0], 0.97, 0.1 + j[2]), (1.0, 0.0, -0.3), self.one_arm_side()
        )

    def drape_next(self) -> _Track:
        b = self.body
        j = self.jitter(0.04)
        pose: Vec = (b.upper_arm / b.arm + j[0], b.forearm / b.arm + j[1], 0.05 + j[2])
        return self.raised_arm(pose, (1.0, -1.0, 0.0), "r")

    def take_picture(self) -> _Track:
        d = np.array([0.15, -0.1, 0.95]) + self.rng.normal(0.0, [0.15, 0.2, 0.0])
        d = 0.98 * d / np.linalg.norm(d)
        return self.raised_arm((d[0], d[1], d[2]), (0.6, -1.0, 0.0), self.one_arm_side())

    def transport(self) -> _Track:
        walk = float(self.rng.uniform(2.5, 3.5))
        times = [0.0, 0.45, 0.45 + walk, 0.9 + walk]
        t = self.frames(times[-1])
        half_gap = 0.22 + float(self.rng.uniform(-0.05, 0.08))
        out = (half_gap - self.body.shoulder_half) / self.body.arm
        hold: Vec = (out, -0.45 + self.jitter(0.05)[1], 0.45)
        poses = [self.REST, hold, hold, self.REST]
        pole: list[Vec] = [self.POLE_DOWN, (0.5, -1.0, 0.0), (0.5, -1.0, 0.0), self.POLE_DOWN]
        tr = self.with_arms(self.still(t), t, times, poses, poses, pole, pole)
        direction = self.rng.choice([(0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0)])
        return self.walk(tr, t, times[1], times[2], speed=0.6, direction=np.asarray(direction))

    def draping(self) -> _Track:
        dur = float(self.rng.uniform(3.0, 4.0))
        t = self.frames(dur)
        tr = self.still(t)
        lean = float(self.rng.uniform(0.35, 0.6))
        ramp = _keys(t, [0.0, 0.6, dur - 0.6, dur], [[0.0], [1.0], [1.0], [0.0]])[:, 0]
        period = float(self.rng.uniform(0.9, 1.4))
        phase = 2 * math.pi * t / period + self.rng.uniform(0, 2 * math.pi)
        base = np.array([0.0, -0.55, 0.55])
        rest = np.asarray(self.REST)
        arms = {}
        for side, sign in (("r", 1.0), ("l", -1.0)):
            # Hands sweep together side to side (out is mirrored per arm, hence the sign).
            stroke = np.stack(
                [sign * 0.18 * np.sin(phase), 0.03 * np.cos(2 * phase), 0.1 * np.cos(phase)], axis=1
            )
            keys = rest + ramp[:, None] * (base + stroke - rest)
            arms[side] = self.arm(side, keys)
        pole = self.pole("r", np.tile((0.5, -1.0, 0.0), (len(t), 1)))
        return replace(
            tr,
            wrist_r=arms["r"],
            wrist_l=arms["l"],
            pole_r=pole,
            pole_l=pole * np.array([-1.0, 1.0, 1.0]),
            lean=0.03 + lean * ramp,
        )

    # --- unknown movements ---

    def walk(
        self, tr: _Track, t: Array, start: float, end: float, speed: float, direction: Array
    ) -> _Track:
        g = _keys(
            t,
            [0.0, start, start + 0.3, end - 0.3, end, t[-1] + 1e-3],
            [[0.0], [0.0], [1.0], [1.0], [0.0], [0.0]],
        )[:, 0]
        cadence = float(self.rng.uniform(1.6, 2.0)) * 2 * math.pi
        phase = np.cumsum(g * cadence / self.fps * self.tempo)
        velocity = g[:, None] * speed * self.tempo * direction[None, :]
        return replace(tr, gait=g, phase=phase, velocity=velocity)

    def walking(self) -> _Track:
        dur = float(self.rng.uniform(3.0, 4.5))
        t = self.frames(dur)
        tr = self.walk(
            self.still(t), t, 0.0, dur, float(self.rng.uniform(0.9, 1.4)), np.array([0.0, 0.0, 1.0])
        )
        swing = float(self.rng.uniform(0.1, 0.25)) * tr.gait * np.sin(tr.phase)
        rest = np.asarray(self.REST)
        arms = {
            side: self.arm(
                side,
                rest + np.stack([np.zeros_like(swing), 0.2 * np.abs(swing), sign * swing], axis=1),
            )
            for side, sign in (("r", 1.0), ("l", -1.0))
        }
        turn = np.full(len(t), float(self.rng.normal(0.0, 0.3)))
        return replace(tr, wrist_r=arms["r"], wrist_l=arms["l"], turn=turn)

    def standing(self) -> _Track:
        dur = float(self.rng.uniform(3.0, 4.5))
        t = self.frames(dur)
        mid = -self.body.shoulder_half / self.body.arm
        idle: list[Vec] = [self.REST, (mid + 0.05, -0.6, 0.3), (0.25, -0.6, -0.05)]
        pose = idle[int(self.rng.integers(len(idle)))]
        k = max(2, int(dur / 0.8))
        times = list(np.linspace(0.0, dur, k))
        right = np.asarray(pose) + self.rng.normal(0.0, 0.04, (k, 3))
        left = np.asarray(pose) + self.rng.normal(0.0, 0.04, (k, 3))
        tr = self.with_arms(self.still(t), t, times, right, left)
        sway = 0.05 * np.sin(2 * math.pi * t / self.rng.uniform(2.0, 4.0))
        velocity = np.stack([sway, np.zeros_like(sway), np.zeros_like(sway)], axis=1)
        turn = 0.15 * np.sin(2 * math.pi * t / self.rng.uniform(3.0, 6.0))
        return replace(tr, velocity=velocity, turn=turn)

    def reaching(self) -> _Track:
        side = self.one_arm_side()
        high = self.rng.random() < 0.25
        up = self.rng.uniform(0.35, 0.6) if high else self.rng.uniform(-0.65, 0.0)
        d = np.array([self.rng.uniform(-0.2, 0.5), up, self.rng.uniform(0.5, 0.85)])
        d = float(self.rng.uniform(0.75, 0.95)) * d / np.linalg.norm(d)
        hold = float(self.rng.uniform(0.1, 0.35))
        times = [0.0, 0.6, 0.6 + hold, 1.2 + hold]
        t = self.frames(times[-1])
        poses: list[Vec] = [self.REST, (d[0], d[1], d[2]), (d[0], d[1], d[2]), self.REST]
        poles: list[Vec] = [self.POLE_DOWN, (0.6, -1.0, 0.0), (0.6, -1.0, 0.0), self.POLE_DOWN]
        tr = (
            self.with_arms(self.still(t), t, times, right=poses, pole_r=poles)
            if side == "r"
            else self.with_arms(self.still(t), t, times, left=poses, pole_l=poles)
        )
        lean = (
            0.03
            + (0.0 if high else float(self.rng.uniform(0.05, 0.3)))
            * _keys(t, times, [[0.0], [1.0], [1.0], [0.0]])[:, 0]
        )
        return replace(tr, lean=lean)

    def idle(self, frames: int) -> _Track:
        """Standing still-ish for ``frames`` frames, between movements."""
        t = np.arange(frames) / self.fps * self.tempo
        tr = self.still(t)
        sway = 0.03 * np.sin(2 * math.pi * t / self.rng.uniform(2.0, 4.0))
        velocity = np.stack([sway, np.zeros_like(sway), np.zeros_like(sway)], axis=1)
        return replace(tr, velocity=velocity)

    def motion(self, name: str) -> _Track:
        makers: dict[str, Callable[[], _Track]] = {
            "Detection": self.detection,
            "Inspection": self.inspection,
            "Transport": self.transport,
            "Draping": self.draping,
            "DrapeNext": self.drape_next,
            "TakePicture": self.take_picture,
            "walking": self.walking,
            "standing": self.standing,
            "reaching": self.reaching,
        }
        if name not in makers:
            known = ", ".join(makers)
            raise ModelError(Issue(f"unknown movement {name!r} (one of {known})", field="script"))
        return makers[name]()

    # --- rendering ---

    def render(self, tr: _Track, yaw0: float, root0: Array) -> Array:
        """Joint positions ``(T, 19, 3)`` in the camera frame (no noise yet)."""
        b = self.body
        n = len(tr)
        dt = 1.0 / self.fps
        yaw = yaw0 + np.cumsum(tr.turn) * dt
        cy, sy = np.cos(yaw), np.sin(yaw)

        def to_world(p: Array) -> Array:  # (T, ..., 3) body frame -> world, about y
            x, y, z = p[..., 0], p[..., 1], p[..., 2]
            c = cy.reshape((n,) + (1,) * (p.ndim - 2))
            s = sy.reshape((n,) + (1,) * (p.ndim - 2))
            return np.stack([c * x + s * z, y, -s * x + c * z], axis=-1)

        root = root0 + np.cumsum(to_world(tr.velocity) * dt, axis=0)
        # Legs: thigh swing and knee flexion from the gait cycle; the lower foot stays on the floor.
        legs = {}
        for side, offset in (("r", 0.0), ("l", math.pi)):
            ph = tr.phase + offset
            hip_a = 0.42 * tr.gait * np.sin(ph)
            knee = 0.05 + 0.9 * tr.gait * np.maximum(0.0, np.cos(ph))
            legs[side] = (hip_a, hip_a - knee)
        drop = [b.thigh * np.cos(a) + b.shin * np.cos(k) for a, k in legs.values()]
        pelvis_y = np.maximum(*drop) + b.ankle
        pelvis = np.stack([np.zeros(n), pelvis_y, np.zeros(n)], axis=1)
        joints: dict[str, Array] = {"pelvis": pelvis}
        for side, sign in (("r", -1.0), ("l", 1.0)):
            a, k = legs[side]
            hip = pelvis + np.array([sign * b.hip_half, 0.0, 0.0])
            knee = hip + b.thigh * np.stack([np.zeros(n), -np.cos(a), np.sin(a)], axis=1)
            ankle = knee + b.shin * np.stack([np.zeros(n), -np.cos(k), np.sin(k)], axis=1)
            joints.update({f"{side}_hip": hip, f"{side}_knee": knee, f"{side}_ankle": ankle})
        # Upper body in the torso frame (origin at the pelvis), then leaned forward.
        h = b.height
        neck = np.tile([0.0, b.torso, 0.0], (n, 1))
        upper = {"neck": neck, "nose": neck + np.array([0.0, 0.07 * h, 0.05 * h])}
        for side, sign in (("r", -1.0), ("l", 1.0)):
            shoulder = neck + np.array([sign * b.shoulder_half, -0.02 * h, 0.0])
            wrist_rel = tr.wrist_r if side == "r" else tr.wrist_l
            pole = tr.pole_r if side == "r" else tr.pole_l
            elbow, wrist = _two_bone_ik(wrist_rel, pole, b.upper_arm, b.forearm)
            upper.update(
                {
                    f"{side}_shoulder": shoulder,
                    f"{side}_elbow": shoulder + elbow,
                    f"{side}_wrist": shoulder + wrist,
                    f"{side}_eye": upper["nose"]
                    + np.array([sign * 0.018 * h, 0.02 * h, -0.015 * h]),
                    f"{side}_ear": upper["nose"]
                    + np.array([sign * 0.045 * h, 0.005 * h, -0.06 * h]),
                }
            )
        c, s = np.cos(tr.lean)[:, None], np.sin(tr.lean)[:, None]
        for name, p in upper.items():
            y, z = p[:, 1:2], p[:, 2:3]
            joints[name] = pelvis + np.concatenate([p[:, :1], c * y - s * z, s * y + c * z], 1)
        body = np.stack([joints[j] for j in COCO19.joints], axis=1)
        out: Array = to_world(body) + root[:, None, :]
        return out


def _two_bone_ik(target: Array, pole: Array, l1: float, l2: float) -> tuple[Array, Array]:
    """Elbow and wrist (relative to the shoulder) reaching ``target``, bending towards ``pole``."""
    dist = np.linalg.norm(target, axis=1, keepdims=True)
    u = target / np.maximum(dist, 1e-9)
    d = np.clip(dist, abs(l1 - l2) + 1e-3, (l1 + l2) * 0.999)
    a = (l1**2 - l2**2 + d**2) / (2 * d)
    h = np.sqrt(np.maximum(l1**2 - a**2, 0.0))
    perp = pole - (pole * u).sum(axis=1, keepdims=True) * u
    perp /= np.maximum(np.linalg.norm(perp, axis=1, keepdims=True), 1e-9)
    elbow = a * u + h * perp
    return elbow, d * u


def _sensor(x: Array, subject: Subject, rng: np.random.Generator, fps: float) -> FloatArray:
    """Pose-estimator noise and occlusions: jitter, a per-joint bias, missing joints and frames.

    ``subject.occlusion`` is the expected number of occluded-joint stretches per 2.6 s (one window).
    """
    n, v, _ = x.shape
    bias = rng.normal(0.0, subject.noise, (1, v, 3))
    y = x + bias + rng.normal(0.0, subject.noise, x.shape)
    seconds = n / fps
    for _ in range(rng.poisson(subject.occlusion * seconds / 2.6)):
        length = int(rng.uniform(0.2, 1.5) * fps)
        start = int(rng.integers(0, max(1, n - length)))
        y[start : start + length, int(rng.integers(v))] = np.nan
    for _ in range(rng.poisson(0.1 * seconds / 2.6)):
        start = int(rng.integers(0, n))
        y[start : start + int(rng.integers(1, 5))] = np.nan
    return y.astype(np.float32)


@dataclass(frozen=True)
class SyntheticConfig:
    """Size and shape of a synthetic dataset.

    Attributes:
        subjects: Number of performers (ids 1..subjects).
        repetitions: Sequences per subject and gesture.
        unknown_repetitions: Sequences per subject and unknown movement.
        window_s: Seconds per sequence (the streaming window).
        fps: Frames per second.
        seed: Seeds everything.
    """

    subjects: int = 12
    repetitions: int = 20
    unknown_repetitions: int = 10
    window_s: float = 2.6
    fps: float = 30.0
    seed: int = 0


def _window(puppet: _Puppet, name: str, frames: int) -> Array:
    """A ``frames``-long clip showing ``name``: a gesture with idle around it at a random place, or
    a random stretch of an activity."""
    rng = puppet.rng
    core = puppet.motion(name)
    if name in ACTIVITIES:
        track = _Track.concat([puppet.idle(max(0, frames - len(core))), core])
        start = int(rng.integers(0, len(track) - frames + 1))
    else:
        # A short gesture starts anywhere that keeps all but a tenth of it inside the window.
        margin = len(core) // 10
        slack = frames - len(core)
        lead = int(rng.integers(min(0, slack) - margin, max(0, slack) + margin + 1))
        before = puppet.idle(max(lead, 0) + frames)
        track = _Track.concat([before, core, puppet.idle(frames)])
        start = len(before) - lead
    yaw = math.pi + puppet.s.facing + float(rng.normal(0.0, 0.15))
    root = np.array([rng.uniform(-0.5, 0.5), 0.0, rng.uniform(2.5, 3.5)])
    full = puppet.render(track, yaw, root)
    return full[start : start + frames]


def synthetic_dataset(config: SyntheticConfig) -> SkeletonDataset:
    """The synthetic draping-gesture dataset: windows of every class for every subject."""
    rng = np.random.default_rng(config.seed)
    frames = round(config.window_s * config.fps)
    xs, labels, subjects = [], [], []
    plan = [(g, CLASS_NAMES.index(g), config.repetitions) for g in GESTURES]
    plan += [(m, CLASS_NAMES.index(UNKNOWN), config.unknown_repetitions) for m in UNKNOWN_MOTIONS]
    for sid in range(1, config.subjects + 1):
        subject = Subject.sample(sid, rng)
        for name, label, reps in plan:
            for _ in range(reps):
                puppet = _Puppet(subject, rng, config.fps)
                clip = _window(puppet, name, frames)
                xs.append(_sensor(clip, subject, rng, config.fps))
                labels.append(label)
                subjects.append(sid)
    x = np.stack(xs)
    return SkeletonDataset(
        X=x,
        labels=np.array(labels, dtype=np.int64),
        class_names=CLASS_NAMES,
        subjects=np.array(subjects, dtype=np.int64),
        layout=COCO19.name,
        mask=np.ones(x.shape[:2], dtype=bool),
    )


def synthetic_performance(
    script: Sequence[str],
    subject: Subject,
    rng: np.random.Generator,
    fps: float = 30.0,
    pause_s: tuple[float, float] = (1.5, 3.0),
) -> Recording:
    """A synthetic recording: one subject performing ``script`` (motion names), idle in between.

    Timestamps carry a little jitter, and about 1 % of frames are dropped, as in a live stream.
    """
    puppet = _Puppet(subject, rng, fps)
    tracks, segments = [], []
    cursor = 0
    for name in script:
        pause = puppet.idle(int(rng.uniform(*pause_s) * fps))
        puppet = _Puppet(subject, rng, fps)  # each movement gets its own tempo and amplitude
        core = puppet.motion(name)
        tracks += [pause, core]
        cursor += len(pause)
        segments.append((name, cursor / fps, (cursor + len(core)) / fps))
        cursor += len(core)
    tracks.append(puppet.idle(int(rng.uniform(*pause_s) * fps)))
    track = _Track.concat(tracks)
    yaw = math.pi + subject.facing
    clean = puppet.render(track, yaw, np.array([0.0, 0.0, 3.0]))
    joints = _sensor(clean, subject, rng, fps)
    times = np.arange(len(joints)) / fps + rng.normal(0.0, 0.002, len(joints))
    keep = rng.random(len(joints)) > 0.01
    return Recording(times[keep], joints[keep], COCO19.name, tuple(segments))


def example_recording(script: Sequence[str], seed: int) -> Recording:
    """The recorded example stream: ``script`` by a performer no training set has (id 0)."""
    rng = np.random.default_rng(seed)
    return synthetic_performance(script, Subject.sample(0, rng), rng)
