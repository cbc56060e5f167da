"""Independent numpy implementations of the plant equations of docs/plant.md (tests only).

Written from the equations in docs/plant.md, not generated from the Modelica sources, so that a
mismatch with an exported FMU points at either the Modelica model, the exporter, or the
documentation. Parameter defaults are read from the parameter tables of docs/plant.md, so a
default changed in the documentation but not in the model (or the other way round) fails the
physics tests.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

WHEELS = ("FL", "FR", "RL", "RR")

#: docs/plant.md, whose parameter tables give the documented values
PLANT_DOC = Path(__file__).resolve().parents[1] / "docs" / "plant.md"


def documented_parameters(section: int, doc: Path = PLANT_DOC) -> dict[str, float]:
    """The parameter table of section ``section`` of ``doc``: ``| names | values | unit | ... |``
    rows, names and values of a row split at commas; rows without numbers (the header, "as
    sections 1-2") are passed over."""
    text = doc.read_text(encoding="utf-8")
    found = re.search(rf"^## {section}\. [^\n]*\n(.*?)(?=^## |\Z)", text, re.M | re.S)
    if found is None:
        raise ValueError(f"{doc}: no section '## {section}.'")
    out: dict[str, float] = {}
    for line in found.group(1).splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if not line.startswith("|") or len(cells) < 3:
            continue
        names = [n.strip() for n in cells[0].split(",")]
        try:
            values = [float(v) for v in cells[1].split(",")]
        except ValueError:
            continue
        if len(names) != len(values):
            raise ValueError(f"{doc} section {section}: {len(names)} names and {len(values)} values in {line!r}")
        out.update(zip(names, values))
    if not out:
        raise ValueError(f"{doc} section {section}: no parameter table")
    return out


EDWM = documented_parameters(1)
TIRE = documented_parameters(2)
VEHICLE = documented_parameters(3)
DYNO = documented_parameters(4)


def edwm_matrices(R=0.25, L=1e-3, Ka=0.8, Kt=0.8, J=1.2, b=0.05, r=0.3):
    """A [2x2], B [2], D [2] of the linear EDWM x = [i, w], u = U, d = Fx: L di/dt = U - R i - Ka w,
    J dw/dt = Kt i - b w - r Fx."""
    A = np.array([[-R / L, -Ka / L], [Kt / J, -b / J]])
    B = np.array([1.0 / L, 0.0])
    D = np.array([0.0, -r / J])
    return A, B, D


def edwm_rhs(x, U, Fx, p=EDWM):
    """d/dt [i, w, T] of the EDWM with winding temperature."""
    i, w, T = x
    R = p["R20"] * (1.0 + p["alphaCu"] * (T - 293.15))
    di = (U - R * i - p["Ka"] * w) / p["L"]
    dw = (p["Kt"] * i - p["b"] * w - p["r"] * Fx) / p["J"]
    dT = p["thermal"] * (i * i * R - (T - p["Tamb"]) / p["Rth"]) / p["Cth"]
    return np.array([di, dw, dT]), R


def _mf(B, C, D, E, s):
    return D * math.sin(C * math.atan(B * s - E * (B * s - math.atan(B * s))))


def tire_forces(kappa, alpha, Fz, p=TIRE, dkappa=0.0):
    """Fx, Fy [N] of the magic formula with friction ellipse and carcass damping
    dX sigmaX dkappa/dt (docs/plant.md section 2); ``dkappa`` = 0 gives the steady forces."""
    FzE = max(Fz, p["FzMin"])
    Dx = p["mu0"] * (1.0 + p["dmu"] * (FzE - p["Fz0"]) / p["Fz0"]) * FzE
    Dy = Dx
    Bx = p["CKx"] * FzE / (p["Cx"] * Dx)
    By = p["CKy"] * FzE / (p["Cy"] * Dy)
    Fx0 = _mf(Bx, p["Cx"], Dx, p["Ex"], kappa)
    Fy0 = _mf(By, p["Cy"], Dy, p["Ey"], alpha)
    lam2 = (Fx0 / Dx) ** 2 + (Fy0 / Dy) ** 2
    s = 1.0 / math.sqrt(lam2) if lam2 > 1.0 else 1.0
    return s * Fx0 + p["dX"] * p["sigmaX"] * dkappa, s * Fy0


def slip_rates(kappa, alpha, vx, vy, w, r, p=TIRE):
    """d kappa/dt, d alpha/dt of the relaxation-length slip states."""
    vref = math.sqrt(vx * vx + p["vLow"] ** 2)
    return ((r * w - vx - vref * kappa) / p["sigmaX"], (-vy - vref * alpha) / p["sigmaY"])


class VehicleReference:
    """Vehicle4WIDEV: state [vx, vy, yaw_rate, axLT, ayLT, (i, w, T, kappa, alpha) x 4]."""

    def __init__(self, vehicle=None, edwm=None, tire=None):
        self.v = dict(VEHICLE, **(vehicle or {}))
        self.e = dict(EDWM, **(edwm or {}))
        self.t = dict(TIRE, **(tire or {}))

    def initial_state(self):
        x = np.zeros(25)
        x[0] = self.v["vx0"]
        for k in range(4):
            x[5 + 5 * k + 1] = self.v["vx0"] / self.e["r"]
            x[5 + 5 * k + 2] = 293.15
        return x

    def evaluate(self, x, U, delta):
        """Derivative and a dict of outputs (testbench signal names)."""
        v, e = self.v, self.e
        vx, vy, yr, axLT, ayLT = x[:5]
        L = v["lf"] + v["lr"]
        m, h, tw, g = v["m"], v["h"], v["tw"], v["g"]
        Fz = {
            "FL": m / (2 * L) * (g * v["lr"] - axLT * h) - m * ayLT * h * v["lr"] / (L * tw),
            "FR": m / (2 * L) * (g * v["lr"] - axLT * h) + m * ayLT * h * v["lr"] / (L * tw),
            "RL": m / (2 * L) * (g * v["lf"] + axLT * h) - m * ayLT * h * v["lf"] / (L * tw),
            "RR": m / (2 * L) * (g * v["lf"] + axLT * h) + m * ayLT * h * v["lf"] / (L * tw),
        }
        pos = {"FL": (v["lf"], tw / 2), "FR": (v["lf"], -tw / 2), "RL": (-v["lr"], tw / 2), "RR": (-v["lr"], -tw / 2)}
        dx = np.zeros(25)
        out = {}
        Fxb, Fyb = {}, {}
        for k, wn in enumerate(WHEELS):
            i, w, T, kap, alp = x[5 + 5 * k : 10 + 5 * k]
            xj, yj = pos[wn]
            vxj, vyj = vx - yr * yj, vy + yr * xj
            d = delta if wn in ("FL", "FR") else 0.0
            vxw = vxj * math.cos(d) + vyj * math.sin(d)
            vyw = -vxj * math.sin(d) + vyj * math.cos(d)
            dkap, dalp = slip_rates(kap, alp, vxw, vyw, w, e["r"], self.t)
            Fx, Fy = tire_forces(kap, alp, Fz[wn], self.t, dkap)
            de, R = edwm_rhs((i, w, T), U[k], Fx, e)
            dx[5 + 5 * k : 10 + 5 * k] = [de[0], de[1], de[2], dkap, dalp]
            Fxb[wn] = Fx * math.cos(d) - Fy * math.sin(d)
            Fyb[wn] = Fx * math.sin(d) + Fy * math.cos(d)
            out.update({f"i_{wn}": i, f"w_{wn}": w, f"Fx_{wn}": Fx, f"Fz_{wn}": Fz[wn], f"R_{wn}": R})
        Fdrag = 0.5 * v["rho"] * v["CdA"] * vx * abs(vx)
        Froll = v["fr"] * m * g * math.tanh(vx / v["vRoll"])
        ax = (sum(Fxb.values()) - Fdrag - Froll) / m
        ay = sum(Fyb.values()) / m
        dx[0] = ax + vy * yr
        dx[1] = ay - vx * yr
        dx[2] = (
            v["lf"] * (Fyb["FL"] + Fyb["FR"])
            - v["lr"] * (Fyb["RL"] + Fyb["RR"])
            + tw / 2 * (Fxb["FR"] + Fxb["RR"] - Fxb["FL"] - Fxb["RL"])
        ) / v["Iz"]
        dx[3] = (ax - axLT) / v["tauLT"]
        dx[4] = (ay - ayLT) / v["tauLT"]
        out.update(vx=vx, vy=vy, yaw_rate=yr, ax=ax, ay=ay, Fdrag=Fdrag, Froll=Froll)
        return dx, out


class DynoReference:
    """ChassisDynamometer: state [i, w, T, kappa, w_roller, Tsensor]."""

    def __init__(self, dyno=None, edwm=None, tire=None):
        self.d = dict(DYNO, **(dyno or {}))
        self.e = dict(EDWM, **(edwm or {}))
        self.t = dict(TIRE, **(tire or {}))

    def initial_state(self):
        return np.array([0.0, 0.0, 293.15, 0.0, 0.0, 0.0])

    def evaluate(self, x, U, T_load=0.0):
        d = self.d
        i, w, T, kap, wr, Ts = x
        vs = d["Rroller"] * wr
        dkap, _ = slip_rates(kap, 0.0, vs, 0.0, w, self.e["r"], self.t)
        Fx, _ = tire_forces(kap, 0.0, d["Fz"], self.t, dkap)
        de, R = edwm_rhs((i, w, T), U, Fx, self.e)
        Fload = d["roadA"] * math.tanh(vs / d["vRoad"]) + d["roadB"] * vs + d["roadC"] * vs * abs(vs)
        dwr = (d["Rroller"] * (Fx - Fload) - T_load) / d["Jroller"]
        dTs = (d["Rroller"] * Fload + T_load - Ts) / d["tauSensor"]
        out = dict(i=i, w=w, Fx=Fx, Fx_sensor=(Ts + d["Jroller"] * dwr) / d["Rroller"], w_roller=wr, R=R)
        return np.array([de[0], de[1], de[2], dkap, dwr, dTs]), out


def simulate(model, segments, dt, x0=None, rtol=1e-9, atol=1e-9):
    """Integrate ``model`` over piecewise-constant inputs with scipy (Radau), sampled every dt.

    Parameters
    ----------
    model
        :class:`VehicleReference` or :class:`DynoReference`.
    segments
        List of ``(t_end, args)``: inputs ``args`` (tuple passed to ``model.evaluate``) hold up
        to ``t_end`` [s]; segments start at 0 and are contiguous.
    dt
        Sample period [s]; ``t_end`` values must be multiples of it.

    Returns
    -------
    t : ndarray [n]
    outputs : dict name -> ndarray [n]   (sample 0 is the initial state)
    """
    x = model.initial_state() if x0 is None else np.array(x0, float)
    t0 = 0.0
    k0 = 0
    times = [0.0]
    outs = [model.evaluate(x, *segments[0][1])[1]]
    for t_end, args in segments:
        k1 = int(round(t_end / dt))
        t_end = k1 * dt
        t_eval = np.minimum(dt * np.arange(k0 + 1, k1 + 1), t_end)
        sol = solve_ivp(
            lambda t, y, *seg_args: model.evaluate(y, *seg_args)[0],
            (t0, t_end),
            x,
            args=tuple(args),
            method="Radau",
            t_eval=t_eval,
            rtol=rtol,
            atol=atol,
        )
        if not sol.success:
            raise RuntimeError(f"reference integration failed: {sol.message}")
        for k in range(sol.y.shape[1]):
            times.append(sol.t[k])
            outs.append(model.evaluate(sol.y[:, k], *args)[1])
        x = sol.y[:, -1]
        t0, k0 = t_end, k1
    return np.array(times), {key: np.array([o[key] for o in outs]) for key in outs[0]}
