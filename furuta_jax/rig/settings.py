"""The rig settings of a run, as one group: :class:`RigSettings`.

Every command (``reproduce``, ``evaluate``, ``map``, ``tune``) carries one ``RigSettings``
(options ``--u-max``, ``--slew-rate``, ``--friction``, ``--ts``, ``--delay``,
``--encoder-counts``, ``--noise-std``, ``--noise-seed``, ``--velocity``, ``--preset``,
``--backlash``, ``--plant``); it turns into the :class:`~furuta_jax.sim.simulation.SimConfig` parts
``actuator``, ``friction``, ``sampling`` and ``backlash`` (:meth:`RigSettings.sim_kwargs`) and into JSON for run records and
fingerprints (:meth:`RigSettings.to_json`: only the settings that are on, so runs
without rig options keep the fingerprints they had before these options existed).

A preset (:mod:`furuta_jax.rig.presets`) fills the motor, friction, encoder and sample
period it defines wherever the settings leave them unset; explicit values win. A plant file
(``--plant``, :mod:`furuta_jax.rig.plant_file`) acts as a preset: its plant and friction, the
motor, encoder and sample period of the rig it names.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

__all__ = ["RigSettings", "RIG_KEYS", "MOTOR_KEYS", "rig_from_args"]

RIG_KEYS = ("u_max", "slew_rate", "friction", "ts", "delay", "encoder_counts", "noise_std", "noise_seed", "velocity",
            "motor", "preset", "backlash", "input", "arm_inertia", "plant_file")
"""The settings' names, as in JSON records and settings files (options: dashes)."""
MOTOR_KEYS = ("R", "kt", "ke", "gear", "v_max")
"""The fields of ``motor`` (:class:`~furuta_jax.rig.actuator.DCMotor`)."""
_NEEDS_TS = ("delay", "encoder_counts", "noise_std", "velocity")


def _option(key: str) -> str:
    return "--" + key.replace("_", "-")


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _integer(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


@dataclasses.dataclass(frozen=True)
class RigSettings:
    """The rig in the loop (every setting ``None`` / off by default: the paper's ideal loop).

    Attributes:
        u_max: actuator torque limit (N m, > 0). slew_rate: slew-rate limit (N m/s, > 0).
        friction: joint friction (b1 N m s/rad, tau_c1 N m, b2 N m s/rad, tau_c2 N m), each >= 0.
        ts: sample period of sampled-data control (s, > 0, a multiple of dt); ``None``: continuous.
        delay: apply each torque one sample late (needs ``ts``).
        encoder_counts: encoder counts per revolution (>= 4; needs ``ts``).
        noise_std: Gaussian noise on each angle reading (rad, >= 0; needs ``ts``).
        noise_seed: seed of that noise (integer >= 0).
        velocity: ``"filter"`` (filtered difference) or ``"exact"`` velocities (needs ``ts``).
        motor: DC motor (R ohm, kt N m/A, ke V s/rad, gear, v_max V) (a preset sets it).
        preset: name of a :mod:`furuta_jax.rig.presets` rig (its plant and controller designs).
        backlash: full dead-band width b of the gear between motor and arm (rad, >= 0; 0: off;
            :class:`~furuta_jax.rig.backlash.Backlash` with its default inertia and contact).
        input: what the motor's drive is given (needs a motor): ``"torque"`` (default: the drive
            cancels the back-EMF with the true rate) or ``"volts"`` (the controller computes the
            voltage with its own arm-rate estimate; :class:`~furuta_jax.rig.actuator.DCMotor`).
        arm_inertia: the preset's arm-inertia reading, ``"rod-end"`` (default) or ``"published"``
            (needs a preset; :func:`~furuta_jax.rig.presets.preset_plant`).
        plant_file: path of a plant file (``*.json``, :mod:`furuta_jax.rig.plant_file`), used as the
            preset (:meth:`with_preset` sets ``preset`` to it); not combined with a named preset.
    """

    u_max: float | None = None
    slew_rate: float | None = None
    friction: tuple[float, float, float, float] | None = None
    ts: float | None = None
    delay: bool = False
    encoder_counts: int | None = None
    noise_std: float | None = None
    noise_seed: int | None = None
    velocity: str | None = None
    motor: tuple[float, float, float, float, float] | None = None
    preset: str | None = None
    backlash: float | None = None
    input: str | None = None
    arm_inertia: str | None = None
    plant_file: str | None = None

    # -- construction
    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None, where: str = "rig") -> "RigSettings":
        """Settings from a mapping (TOML/JSON; keys :data:`RIG_KEYS`, dashes allowed, ``null``: off);
        a preset's values fill those not given. ``ValueError`` names ``where`` and the key."""
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise ValueError(f"{where}: must be an object/table of rig settings")
        values = {str(k).replace("-", "_"): v for k, v in data.items()}
        unknown = sorted(set(values) - set(RIG_KEYS))
        if unknown:
            raise ValueError(f"{where}: unknown rig setting(s) {unknown}; allowed: {list(RIG_KEYS)}")
        if isinstance(values.get("motor"), Mapping):
            motor = values["motor"]
            bad = sorted(set(motor) - set(MOTOR_KEYS)) or sorted(set(MOTOR_KEYS) - set(motor))
            if bad:
                raise ValueError(f"{where}: motor needs exactly the keys {list(MOTOR_KEYS)}; got {sorted(motor)}")
            values["motor"] = tuple(motor[k] for k in MOTOR_KEYS)
        for key in ("friction", "motor"):
            if isinstance(values.get(key), list):
                values[key] = tuple(values[key])
        if values.get("delay") is None:
            values.pop("delay", None)
        return cls(**values).with_preset()

    def with_preset(self) -> "RigSettings":
        """A copy with the preset's (or the plant file's) motor, friction, encoder and sample period where unset."""
        if self.plant_file is not None:
            _check_plant(self)
            self = dataclasses.replace(self, preset=self.plant_file)
        if self.preset is None:
            return self
        from furuta_jax.rig.presets import preset

        p = preset(self.preset)
        fill = {"motor": p.motor, "friction": p.friction, "encoder_counts": p.encoder_counts, "ts": p.ts}
        # A reading of the arm inertia other than the default names its own preset ("qube_servo2/published"),
        # so every command's redesign (keyed by the preset's name) is made on that plant.
        if self.arm_inertia not in (None, "rod-end") and "/" not in self.preset:
            fill["preset"] = f"{self.preset}/{self.arm_inertia}"
        return dataclasses.replace(self, **{k: v for k, v in fill.items() if getattr(self, k) is None or k == "preset"})

    # -- checks
    def validate(self, dt: float | None = None, t_final: float | None = None) -> "RigSettings":
        """Raise ``ValueError`` naming the CLI option of the first bad setting; with ``dt``
        (s) and ``t_final`` (s), also unless ts is a multiple of dt and divides t_final."""
        for key in ("u_max", "slew_rate", "ts"):
            v = getattr(self, key)
            if v is not None and not (_number(v) and v > 0):
                raise ValueError(f"{_option(key)} must be a finite number > 0; got {v!r}")
        for key, n, what in (("friction", 4, "B1,TC1,B2,TC2"), ("motor", 5, "R, kt, ke, gear, v_max")):
            v = getattr(self, key)
            if v is not None and (not isinstance(v, tuple) or len(v) != n or not all(_number(x) and x >= 0 for x in v)):
                raise ValueError(f"{_option(key)} must be {n} finite numbers >= 0 ({what}); got {v!r}")
        if not isinstance(self.delay, bool):
            raise ValueError(f"--delay must be true or false; got {self.delay!r}")
        if self.encoder_counts is not None and not (_integer(self.encoder_counts) and self.encoder_counts >= 4):
            raise ValueError(f"--encoder-counts must be an integer >= 4 (counts per revolution); got {self.encoder_counts!r}")
        if self.noise_std is not None and not (_number(self.noise_std) and self.noise_std >= 0):
            raise ValueError(f"--noise-std must be a finite number >= 0 (rad); got {self.noise_std!r}")
        if self.noise_seed is not None and not (_integer(self.noise_seed) and 0 <= self.noise_seed < 2**32):
            raise ValueError(f"--noise-seed must be an integer >= 0 and < 2**32; got {self.noise_seed!r}")
        if self.backlash is not None and not (_number(self.backlash) and self.backlash >= 0):
            raise ValueError(f"--backlash must be a finite number >= 0 (rad, the full dead-band width; 0: off); "
                             f"got {self.backlash!r}")
        if self.velocity is not None and self.velocity not in ("filter", "exact"):
            raise ValueError(f"--velocity must be one of ['filter', 'exact']; got {self.velocity!r}")
        if self.plant_file is not None:
            _check_plant(self)
        if self.preset is not None:
            from furuta_jax.rig.presets import preset

            preset(self.preset)
        if self.input is not None and self.input not in ("torque", "volts"):
            raise ValueError(f"--input must be one of ['torque', 'volts']; got {self.input!r}")
        if self.input == "volts" and self.motor is None:
            raise ValueError("--input volts needs a motor that takes the voltage: give --preset qube_servo2 "
                             "(or a motor in the rig settings)")
        if self.arm_inertia is not None:
            from furuta_jax.rig.presets import ARM_INERTIA, preset_plant

            if self.arm_inertia not in ARM_INERTIA:
                raise ValueError(f"--arm-inertia must be one of {list(ARM_INERTIA)}; got {self.arm_inertia!r}")
            if self.preset is None:
                raise ValueError("--arm-inertia requires --preset (it picks a reading of the preset's arm inertia)")
            preset_plant(self.preset, self.arm_inertia)
        if self.ts is None:
            for key in _NEEDS_TS:
                if getattr(self, key) not in (None, False):
                    raise ValueError(f"{_option(key)} requires --ts (sampled-data control)")
        elif dt is not None:
            ratio = self.ts / dt
            if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * max(ratio, 1.0):
                raise ValueError(f"--ts must be a multiple of --dt ({dt:g} s); got {self.ts:g} s")
            if t_final is not None:
                samples = t_final / self.ts
                if abs(samples - round(samples)) > 1e-6 * max(samples, 1.0):
                    raise ValueError(f"--ts must divide --t-final ({t_final:g} s); got {self.ts:g} s")
        return self

    # -- uses
    @property
    def active(self) -> bool:
        """Whether any setting is on."""
        return bool(self.to_json())

    def sim_kwargs(self) -> dict[str, Any]:
        """``SimConfig`` keyword arguments ``actuator``, ``friction``, ``sampling`` and ``backlash``
        (validated settings; a backlash of 0 is none)."""
        from furuta_jax.rig.actuator import Actuator, DCMotor
        from furuta_jax.rig.backlash import Backlash
        from furuta_jax.rig.friction import Friction
        from furuta_jax.rig.sensors import Sampling, Sensors

        self.validate()
        actuator = Actuator(u_max=math.inf if self.u_max is None else float(self.u_max),
                            slew_max=math.inf if self.slew_rate is None else float(self.slew_rate),
                            motor=None if self.motor is None else DCMotor(*(float(v) for v in self.motor),
                                                                          input=self.input or "torque"))
        sampling = None
        if self.ts is not None:
            sensors = Sensors(encoder_counts=self.encoder_counts, noise_std=float(self.noise_std or 0.0),
                              seed=int(self.noise_seed or 0), velocity=self.velocity or "filter")
            sampling = Sampling(Ts=float(self.ts), delay=self.delay, sensors=sensors)
        friction = Friction() if self.friction is None else Friction.from_values(self.friction)
        backlash = Backlash(width=float(self.backlash)) if self.backlash else None
        return {"actuator": actuator, "friction": friction, "sampling": sampling, "backlash": backlash}

    def to_json(self) -> dict[str, Any]:
        """The settings that are on, JSON-ready (``{}`` when all are off)."""
        out: dict[str, Any] = {}
        for key in RIG_KEYS:
            v = getattr(self, key)
            if v is None or v is False or (key == "backlash" and v == 0) or (key == "preset" and v == self.plant_file):
                continue
            if key == "motor":
                v = dict(zip(MOTOR_KEYS, (float(x) for x in v)))
            elif isinstance(v, tuple):
                v = [float(x) for x in v]
            elif key in ("u_max", "slew_rate", "ts", "noise_std", "backlash"):
                v = float(v)
            out[key] = v
        return out

    def plant(self, default):
        """The preset's or plant file's plant (:class:`~furuta_jax.model.params.FurutaParams`; with
        ``arm_inertia``'s reading), or ``default`` without either."""
        name = self.plant_file if self.plant_file is not None else self.preset
        if name is None:
            return default
        from furuta_jax.rig.presets import preset_plant

        return preset_plant(name, self.arm_inertia)

    def describe(self) -> str:
        """The settings that are on, for reports ('' when none): ``, u_max 0.5 N m, ts 0.001 s``."""
        units = {"u_max": "N m", "slew_rate": "N m/s", "friction": "(b1, tau_c1, b2, tau_c2)", "ts": "s",
                 "noise_std": "rad", "encoder_counts": "counts/rev", "backlash": "rad"}
        return "".join(f", {k} {v}{' ' + units[k] if k in units else ''}" for k, v in self.to_json().items())


def _check_plant(rig: RigSettings) -> None:
    from furuta_jax.rig.plant_file import is_plant_file

    if not (isinstance(rig.plant_file, str) and is_plant_file(rig.plant_file)):
        raise ValueError(f"--plant must be the path of a plant file ending in .json; got {rig.plant_file!r}")
    if rig.preset not in (None, rig.plant_file):
        raise ValueError("--plant and --preset: give one; a plant file names the rig it belongs to in its "
                         "\"preset\" field (furuta-jax identify --preset NAME writes it)")


def rig_from_args(args) -> RigSettings:
    """The validated-later :class:`RigSettings` of parsed command-line arguments (missing: off)."""
    values = {key: getattr(args, key, None) for key in RIG_KEYS if key != "motor"}
    values["delay"] = bool(values["delay"])
    return RigSettings(**values).with_preset()
