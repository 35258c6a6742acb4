"""The physics world: one object owns the PyBullet client, the bodies and the multi-rate loop.

Everything else (environments, sensing, rendering) asks a :class:`World` for state and
geometry instead of talking to PyBullet directly.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from typing import NamedTuple, Optional

import numpy as np
import pybullet as p

from gym_uav_formation.sim.control import ControlGains, SwarmController, body_wrench
from gym_uav_formation.sim.crazyflie import GRAVITY, CrazyflieParams, load_crazyflie
from gym_uav_formation.sim.obstacles import CylinderField, FieldConfig, ObstacleSpec, is_random_spec, resolve_obstacles
from gym_uav_formation.validation import finite_array
from gym_uav_formation.sim.rotations import quat_to_rotmat, rotation_from_thrust_yaw, rotmat_to_quat, vee

DYNAMICS = ("pybullet", "kinematic")
_PARK_Z = -1000.0  # unused obstacle bodies wait far below the ground, out of every ray and contact
# Collision groups. Obstacles keep PyBullet's default group for static bodies (2), which is what
# the ray-cast sensor looks for; UAVs keep the dynamic default (1). The ground gets its own group
# so rays skip it (the sensor treats the ground analytically) while UAVs still land on it.
OBSTACLE_GROUP, UAV_GROUP, GROUND_GROUP = 2, 1, 4


@dataclass(frozen=True)
class Reference:
    """Commanded state for every UAV at one control tick (world frame, SI units)."""

    pos: np.ndarray  # (N, 3) m
    vel: np.ndarray  # (N, 3) m/s
    acc: np.ndarray  # (N, 3) m/s^2
    yaw: np.ndarray  # (N,) rad

    @classmethod
    def make(cls, num_uavs: int, pos, vel=None, acc=None, yaw=None) -> "Reference":
        """Validate shapes and finiteness; missing derivatives and yaw default to zero."""
        n = num_uavs

        def arr(name, value, shape):
            return np.zeros(shape) if value is None else finite_array(f"reference {name}", value, shape)

        if pos is None:
            raise ValueError("reference pos is required")
        return cls(arr("pos", pos, (n, 3)), arr("vel", vel, (n, 3)), arr("acc", acc, (n, 3)), arr("yaw", yaw, (n,)))


@dataclass(frozen=True)
class SwarmState:
    """State of all UAVs, world frame: (N, ...) arrays (copies; safe to keep)."""

    pos: np.ndarray  # (N, 3) m
    quat: np.ndarray  # (N, 4) x, y, z, w
    vel: np.ndarray  # (N, 3) m/s
    angvel: np.ndarray  # (N, 3) rad/s, world frame
    rpm: np.ndarray  # (N, 4) last rotor command (zeros in kinematic mode)

    @property
    def rotation(self) -> np.ndarray:
        return quat_to_rotmat(self.quat)


@dataclass(frozen=True)
class FlightLog:
    """What :meth:`World.fly` recorded, one row per control tick."""

    times: np.ndarray  # (T,) world time after each tick, s
    pos: np.ndarray  # (T, N, 3) m
    vel: np.ndarray  # (T, N, 3) m/s
    obstacle: np.ndarray  # (T, N) bool: touched an obstacle during the tick
    ground: np.ndarray  # (T, N) bool
    uav: np.ndarray  # (T, N) bool: touched another UAV
    contacts: list  # every Contact event

    @property
    def any(self) -> np.ndarray:
        return self.obstacle | self.ground | self.uav


class Contact(NamedTuple):
    """One UAV touching something during one physics step of the last control period."""

    step: int  # physics step index since reset
    uav: int
    kind: str  # "obstacle" | "ground" | "uav"
    other: int  # obstacle index in the field, other UAV index, or -1 for the ground


def default_start_positions(num_uavs: int, center: tuple[float, float], altitude: float = 1.5, spacing: float = 1.0) -> np.ndarray:
    """A square grid with ``spacing`` metres between UAVs, centred on ``center`` at ``altitude``."""
    cols = int(np.ceil(np.sqrt(num_uavs)))
    idx = np.arange(num_uavs)
    grid = np.stack([idx // cols, idx % cols], axis=1).astype(float)
    grid -= grid.mean(axis=0)
    xy = np.asarray(center, dtype=float) + spacing * grid
    return np.column_stack([xy, np.full(num_uavs, altitude)])


def display_available() -> bool:
    """Whether a GUI can open (on Linux: DISPLAY or WAYLAND_DISPLAY is set)."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class World:
    """A Crazyflie swarm among static vertical cylinders, simulated by PyBullet.

    The multi-rate loop: one :meth:`step` is one control period (``1 / ctrl_hz`` s). The
    controller runs once for the whole swarm, then ``physics_hz / ctrl_hz`` physics steps
    apply the held rotor wrench. Contacts are read after every physics step.

    Args:
        num_uavs: number of Crazyflies (>= 1).
        obstacles: a density preset (``"none"``, ``"low"``, ``"medium"``, ``"high"``), a count,
            a :class:`CylinderField`, ``(K, 4)`` rows ``(x, y, radius, height)`` or a JSON path.
            Presets and counts draw a new field on every reset.
        field_config: area, size ranges, spacing and start keep-out of generated fields.
        physics_hz: physics rate (240 by default); must be a multiple of ``ctrl_hz``.
        ctrl_hz: control rate (48 by default).
        dynamics: ``"pybullet"`` (rotor forces, default) or ``"kinematic"`` (bodies follow the
            reference exactly: cheap, for training; contacts are checked at the control rate).
        drag: rotor drag ``-c * sum(w) * v_body`` per axis (off by default; costs one state read
            per UAV per physics step).
        gui: open the PyBullet GUI (needs a display; raises ``RuntimeError`` without one).
        urdf: path of the vehicle URDF (default: the packaged ``cf2x.urdf``).
        gains: controller gains.
        seed: seed of the obstacle RNG used by the first :meth:`reset`.
        contact_margin: a contact counts when the contact distance is at most this (m).
    """

    def __init__(
        self,
        num_uavs: int = 6,
        *,
        obstacles: ObstacleSpec = "medium",
        field_config: FieldConfig = FieldConfig(),
        physics_hz: int = 240,
        ctrl_hz: int = 48,
        dynamics: str = "pybullet",
        drag: bool = False,
        gui: bool = False,
        urdf: Optional[str] = None,
        gains: ControlGains = ControlGains(),
        seed: Optional[int] = None,
        contact_margin: float = 0.0,
    ) -> None:
        if isinstance(num_uavs, bool) or not isinstance(num_uavs, (int, np.integer)) or num_uavs < 1:
            raise ValueError(f"num_uavs must be a positive integer, got {num_uavs!r}")
        for name, rate in (("physics_hz", physics_hz), ("ctrl_hz", ctrl_hz)):
            if isinstance(rate, bool) or not isinstance(rate, (int, np.integer)) or rate <= 0:
                raise ValueError(f"{name} must be a positive integer, got {rate!r}")
        if physics_hz % ctrl_hz:
            raise ValueError(f"physics_hz={physics_hz} is not a multiple of ctrl_hz={ctrl_hz}")
        if dynamics not in DYNAMICS:
            raise ValueError(f"dynamics must be one of {DYNAMICS}, got {dynamics!r}")
        field_config.validate()
        if gui and not display_available():
            raise RuntimeError("gui=True needs a display (DISPLAY is not set); use the default DIRECT mode headless")

        self.num_uavs = int(num_uavs)
        self.physics_hz, self.ctrl_hz = int(physics_hz), int(ctrl_hz)
        self.substeps = self.physics_hz // self.ctrl_hz
        self.physics_dt, self.ctrl_dt = 1.0 / self.physics_hz, 1.0 / self.ctrl_hz
        self.dynamics, self.drag, self.gui = dynamics, bool(drag), bool(gui)
        self.field_config = field_config
        self.contact_margin = float(contact_margin)
        self.params: CrazyflieParams = load_crazyflie(urdf)
        self.controller = SwarmController(self.params, self.num_uavs, self.ctrl_dt, gains)
        self._obstacle_spec = obstacles
        self._rng = np.random.default_rng(seed)
        self._client: Optional[int] = None

        self._client = p.connect(p.GUI if gui else p.DIRECT)
        if self._client < 0:
            raise RuntimeError("could not connect to PyBullet (only one GUI client may exist per process)")
        c = self._client
        p.setGravity(0, 0, -GRAVITY, physicsClientId=c)
        # collisionFilterMode=0: a pair collides only if each body's group is in the other's mask
        # (PyBullet's default OR rule would let the ground touch every parked or standing obstacle)
        p.setPhysicsEngineParameter(fixedTimeStep=self.physics_dt, numSubSteps=0, deterministicOverlappingPairs=1,
                                    collisionFilterMode=0, physicsClientId=c)
        plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=c)
        self.ground_id = p.createMultiBody(0, plane, physicsClientId=c)
        p.setCollisionFilterGroupMask(self.ground_id, -1, GROUND_GROUP, UAV_GROUP, physicsClientId=c)
        urdf_file = str(self.params.urdf)
        self.uav_ids = [
            p.loadURDF(urdf_file, [0, 0, 1 + i], flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
            for i in range(self.num_uavs)
        ]
        for b in self.uav_ids:
            # PyBullet's default damping (0.04) is not physics: rotor drag is modelled explicitly.
            p.changeDynamics(b, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        self._pool: dict[tuple[float, float], list[int]] = {}
        self._obstacle_ids: list[int] = []
        self._body_kind: dict[int, tuple[str, int]] = {}
        self.obstacles = CylinderField()
        self.reset()

    # ------------------------------------------------------------------ lifecycle
    @property
    def client_id(self) -> int:
        self._check_open()
        return self._client

    @property
    def closed(self) -> bool:
        return self._client is None

    def _check_open(self) -> None:
        if self._client is None:
            raise RuntimeError("this World is closed")

    def close(self) -> None:
        """Disconnect the client. Safe to call more than once."""
        if self._client is not None:
            try:
                p.disconnect(physicsClientId=self._client)
            finally:
                self._client = None

    def __enter__(self) -> "World":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass

    def reset(
        self,
        seed: Optional[int] = None,
        *,
        positions=None,
        yaw=None,
        obstacles: ObstacleSpec | str = "keep-spec",
    ) -> SwarmState:
        """Place the swarm at rest and (re)build the obstacle field, without reloading anything.

        Args:
            seed: reseeds the obstacle RNG (Gymnasium semantics: ``None`` continues the stream).
            positions: (N, 3) start positions; default a 1 m grid around the keep-out centre at 1.5 m.
            yaw: (N,) start headings (rad), default 0.
            obstacles: a new obstacle spec for this and later resets (default: keep the current one).
        """
        self._check_open()
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        if not (isinstance(obstacles, str) and obstacles == "keep-spec"):
            self._obstacle_spec = obstacles
        if positions is None:
            positions = default_start_positions(self.num_uavs, self.field_config.keepout_center)
        pos = Reference.make(self.num_uavs, positions, yaw=yaw)
        new_field = resolve_obstacles(self._obstacle_spec, self._rng, self.field_config)
        self._place_obstacles(new_field)

        c = self._client
        quat = rotmat_to_quat(rotation_from_thrust_yaw(np.tile([0.0, 0.0, 1.0], (self.num_uavs, 1)), pos.yaw))
        for b, xyz, q in zip(self.uav_ids, pos.pos.tolist(), quat.tolist()):
            p.resetBasePositionAndOrientation(b, xyz, q, physicsClientId=c)
            p.resetBaseVelocity(b, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        self.controller.reset()
        self.armed = np.ones(self.num_uavs, dtype=bool)
        self.time = 0.0
        self.physics_steps = 0
        self._state = SwarmState(pos.pos, quat, np.zeros((self.num_uavs, 3)), np.zeros((self.num_uavs, 3)), np.zeros((self.num_uavs, 4)))
        self.contacts: list[Contact] = []
        return self.state

    def _place_obstacles(self, field: CylinderField) -> None:
        """Reuse pooled bodies of identical shape; create only the missing ones."""
        c = self._client
        free = {k: list(v) for k, v in self._pool.items()}
        ids = []
        for x, y, r, h in field.data.tolist():
            key = (r, h)
            bucket = free.get(key)
            if bucket:
                b = bucket.pop()
            else:
                shape = p.createCollisionShape(p.GEOM_CYLINDER, radius=r, height=h, physicsClientId=c)
                b = p.createMultiBody(0, shape, -1, basePosition=[x, y, h / 2], useMaximalCoordinates=True, physicsClientId=c)
                p.changeVisualShape(b, -1, rgbaColor=[0.55, 0.55, 0.58, 1.0], physicsClientId=c)
                self._pool.setdefault(key, []).append(b)
            p.resetBasePositionAndOrientation(b, [x, y, h / 2], [0, 0, 0, 1], physicsClientId=c)
            ids.append(b)
        for k, bucket in free.items():
            for j, b in enumerate(bucket):
                p.resetBasePositionAndOrientation(b, [1e4 + 10 * j, 10 * len(k), _PARK_Z], [0, 0, 0, 1], physicsClientId=c)
        self._obstacle_ids = ids
        self.obstacles = field
        self._body_kind = {self.ground_id: ("ground", -1)}
        self._body_kind.update({b: ("obstacle", i) for i, b in enumerate(ids)})
        self._body_kind.update({b: ("uav", i) for i, b in enumerate(self.uav_ids)})
        self._uav_index = {b: i for i, b in enumerate(self.uav_ids)}

    def disarm(self, uavs) -> None:
        """Stop the rotors of ``uavs`` (indices or a boolean mask) until the next reset.

        Disarmed UAVs fall and rest under gravity in pybullet mode and stay put in kinematic mode.
        """
        mask = np.zeros(self.num_uavs, dtype=bool)
        mask[np.asarray(uavs)] = True
        self.armed &= ~mask

    @property
    def obstacle_ids(self) -> list[int]:
        """PyBullet body ids of the current obstacles, in field order."""
        return list(self._obstacle_ids)

    @property
    def obstacles_random(self) -> bool:
        return is_random_spec(self._obstacle_spec)

    # ------------------------------------------------------------------ stepping
    @property
    def state(self) -> SwarmState:
        s = self._state
        return SwarmState(s.pos.copy(), s.quat.copy(), s.vel.copy(), s.angvel.copy(), s.rpm.copy())

    def step(self, reference: Reference | np.ndarray, vel=None, acc=None, yaw=None) -> SwarmState:
        """Advance one control period towards ``reference``.

        ``reference`` is a :class:`Reference`, or the (N, 3) positions with optional
        ``vel``, ``acc`` (N, 3) and ``yaw`` (N,). Contacts of this period land in
        :attr:`contacts`.
        """
        self._check_open()
        if not isinstance(reference, Reference):
            reference = Reference.make(self.num_uavs, reference, vel, acc, yaw)
        elif reference.pos.shape != (self.num_uavs, 3):
            raise ValueError(f"reference is for {reference.pos.shape[0]} UAVs, the world has {self.num_uavs}")
        self.contacts = []
        if self.dynamics == "pybullet":
            self._step_physics(reference)
        else:
            self._step_kinematic(reference)
        self.time = self.physics_steps * self.physics_dt
        return self.state

    def _step_physics(self, ref: Reference) -> None:
        c, s = self._client, self._state
        rpm = self.controller(s.pos, s.quat, s.vel, s.angvel, ref.pos, ref.vel, ref.acc, ref.yaw)
        rpm[~self.armed] = 0.0
        wrench = body_wrench(self.params, rpm)
        thrust = wrench[:, 0]
        torques = wrench[:, 1:].tolist()
        forces = np.zeros((self.num_uavs, 3))
        forces[:, 2] = thrust
        force_list = forces.tolist()
        drag_k = self.params.drag_coeff * np.sum(rpm * (2 * np.pi / 60), axis=1, keepdims=True) if self.drag else None
        apply_force, apply_torque, step = p.applyExternalForce, p.applyExternalTorque, p.stepSimulation
        origin, frame = [0.0, 0.0, 0.0], p.LINK_FRAME
        for _ in range(self.substeps):
            if drag_k is not None:
                pos, quat, vel, _ = self._read_state()
                v_body = np.einsum("nji,nj->ni", quat_to_rotmat(quat), vel)
                f = forces - drag_k * v_body
                force_list = f.tolist()
            for b, f, t in zip(self.uav_ids, force_list, torques):
                apply_force(b, -1, f, origin, frame, physicsClientId=c)
                apply_torque(b, -1, t, frame, physicsClientId=c)
            step(physicsClientId=c)
            self._collect_contacts()
            self.physics_steps += 1
        pos, quat, vel, angvel = self._read_state()
        self._state = SwarmState(pos, quat, vel, angvel, rpm)

    def _hold_disarmed(self, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray):
        """Kinematic mode: disarmed UAVs stay where they are (arrays (..., N, 3))."""
        if self.armed.all():
            return pos, vel, acc
        hold = ~self.armed
        pos, vel, acc = pos.copy(), vel.copy(), acc.copy()
        pos[..., hold, :] = self._state.pos[hold]
        vel[..., hold, :] = 0.0
        acc[..., hold, :] = 0.0
        return pos, vel, acc

    def _step_kinematic(self, ref: Reference) -> None:
        pos, vel, acc = self._hold_disarmed(ref.pos, ref.vel, ref.acc)
        R = rotation_from_thrust_yaw(acc + GRAVITY * np.array([0.0, 0.0, 1.0]), ref.yaw)
        R_prev = quat_to_rotmat(self._state.quat)
        self._kinematic_tick(pos, vel, rotmat_to_quat(R), self._attitude_rate(R_prev[None], R[None])[0])

    def _attitude_rate(self, R_prev: np.ndarray, R: np.ndarray) -> np.ndarray:
        """World-frame angular velocity (..., N, 3) from the attitude change over one tick (small-angle log map)."""
        Rt = np.swapaxes(R, -1, -2)
        w_body = vee(0.5 * (np.swapaxes(R_prev, -1, -2) @ R - Rt @ R_prev)) / self.ctrl_dt
        return np.einsum("...ij,...j->...i", R_prev, w_body)

    def _kinematic_tick(self, pos: np.ndarray, vel: np.ndarray, quat: np.ndarray, angvel: np.ndarray) -> None:
        c = self._client
        for b, xyz, q in zip(self.uav_ids, pos.tolist(), quat.tolist()):
            p.resetBasePositionAndOrientation(b, xyz, q, physicsClientId=c)
        p.performCollisionDetection(physicsClientId=c)
        self.physics_steps += self.substeps
        self._collect_contacts(step_offset=-1)
        self._state = SwarmState(pos.copy(), quat, vel.copy(), angvel, np.zeros((self.num_uavs, 4)))

    def fly(self, pos, vel=None, acc=None, yaw=None) -> "FlightLog":
        """Fly a whole reference of T control ticks, ``pos``/``vel``/``acc`` (T, N, 3) and ``yaw`` (T, N).

        Equivalent to T calls of :meth:`step`, with one validation and (in kinematic mode) the
        attitudes of all ticks computed at once. Returns the per-tick log.
        """
        self._check_open()
        pos = np.asarray(pos, dtype=np.float64)
        if pos.ndim != 3 or pos.shape[1:] != (self.num_uavs, 3) or pos.shape[0] < 1:
            raise ValueError(f"fly() positions must have shape (T, {self.num_uavs}, 3), got {pos.shape}")
        t = pos.shape[0]
        shape = (t, self.num_uavs)

        def batch(name, value, want):
            return np.zeros(want) if value is None else finite_array(f"fly() {name}", value, want)

        P, V, A, Y = batch("pos", pos, shape + (3,)), batch("vel", vel, shape + (3,)), batch("acc", acc, shape + (3,)), batch("yaw", yaw, shape)
        log_pos, log_vel = np.empty(shape + (3,)), np.empty(shape + (3,))
        kinds = {k: np.zeros(shape, dtype=bool) for k in ("obstacle", "ground", "uav")}
        times, events = np.empty(t), []
        if self.dynamics == "kinematic":
            P, V, A = self._hold_disarmed(P, V, A)
            R = rotation_from_thrust_yaw(A + GRAVITY * np.array([0.0, 0.0, 1.0]), Y)
            Q = rotmat_to_quat(R)
            R_prev = np.concatenate([quat_to_rotmat(self._state.quat)[None], R[:-1]])
            W = self._attitude_rate(R_prev, R)
        for k in range(t):
            self.contacts = []
            if self.dynamics == "pybullet":
                self._step_physics(Reference(P[k], V[k], A[k], Y[k]))
            else:
                self._kinematic_tick(P[k], V[k], Q[k], W[k])
            self.time = self.physics_steps * self.physics_dt
            times[k] = self.time
            log_pos[k], log_vel[k] = self._state.pos, self._state.vel
            for ct in self.contacts:
                if ct.kind in kinds:
                    kinds[ct.kind][k, ct.uav] = True
            events += self.contacts
        return FlightLog(times, log_pos, log_vel, kinds["obstacle"], kinds["ground"], kinds["uav"], events)

    def _read_state(self):
        c = self._client
        get_pose, get_vel = p.getBasePositionAndOrientation, p.getBaseVelocity
        poses = [get_pose(b, physicsClientId=c) for b in self.uav_ids]
        vels = [get_vel(b, physicsClientId=c) for b in self.uav_ids]
        pos = np.array([q[0] for q in poses])
        quat = np.array([q[1] for q in poses])
        vel = np.array([v[0] for v in vels])
        angvel = np.array([v[1] for v in vels])
        return pos, quat, vel, angvel

    def _collect_contacts(self, step_offset: int = 0) -> None:
        points = p.getContactPoints(physicsClientId=self._client)
        if not points:
            return
        margin = self.contact_margin
        pairs = {(pt[1], pt[2]) for pt in points if pt[8] <= margin}  # one entry per touching pair
        kinds, uav_index = self._body_kind, self._uav_index
        step = self.physics_steps + step_offset
        seen = set()
        for a, b in pairs:
            for me, other in ((a, b), (b, a)):
                i = uav_index.get(me)
                if i is None:
                    continue
                kind, j = kinds.get(other, ("unknown", -1))
                if (i, kind, j) not in seen:
                    seen.add((i, kind, j))
                    self.contacts.append(Contact(step, i, kind, j))

    def contact_matrix(self) -> dict[str, np.ndarray]:
        """Per-UAV booleans for the last control period: ``{"obstacle", "ground", "uav", "any"}``."""
        out = {k: np.zeros(self.num_uavs, dtype=bool) for k in ("obstacle", "ground", "uav")}
        for ct in self.contacts:
            if ct.kind in out:
                out[ct.kind][ct.uav] = True
        out["any"] = out["obstacle"] | out["ground"] | out["uav"]
        return out
