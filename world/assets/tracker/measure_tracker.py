#!/usr/bin/env python3
"""Measure a body tracker's error statistics from real Kinect v1 skeleton recordings.

Input: a directory of UTKinect-Action3D joint files, ``joints_sXX_eYY.txt`` (subject XX,
repetition YY). Each line is a frame number followed by 20 joints x y z in metres, in the
Kinect v1 SDK order (see JOINTS). Output: one JSON document on stdout; nothing is written.

Usage:  python3 measure_tracker.py DIR [--still-speed 0.05] [--counter-hz 30] ...

Needs numpy. Method and results: docs/tracker-error-model.md. Lengths are in mm, times in s.
"""
import argparse
import glob
import json
import math
import os
import re
import sys

import numpy as np

JOINTS = [
    "HipCenter", "Spine", "ShoulderCenter", "Head",
    "ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft",
    "ShoulderRight", "ElbowRight", "WristRight", "HandRight",
    "HipLeft", "KneeLeft", "AnkleLeft", "FootLeft",
    "HipRight", "KneeRight", "AnkleRight", "FootRight",
]
J = {n: i for i, n in enumerate(JOINTS)}

BONES = {
    "shoulder_spread": ("ShoulderLeft", "ShoulderRight"),
    "hip_spread": ("HipLeft", "HipRight"),
    "shoulder_elbow_L": ("ShoulderLeft", "ElbowLeft"),
    "shoulder_elbow_R": ("ShoulderRight", "ElbowRight"),
    "elbow_wrist_L": ("ElbowLeft", "WristLeft"),
    "elbow_wrist_R": ("ElbowRight", "WristRight"),
    "hip_knee_L": ("HipLeft", "KneeLeft"),
    "hip_knee_R": ("HipRight", "KneeRight"),
    "knee_ankle_L": ("KneeLeft", "AnkleLeft"),
    "knee_ankle_R": ("KneeRight", "AnkleRight"),
    "shouldercentre_head": ("ShoulderCenter", "Head"),
    "shouldercentre_spine": ("ShoulderCenter", "Spine"),
    "spine_hipcentre": ("Spine", "HipCenter"),
    "shouldercentre_shoulder_L": ("ShoulderCenter", "ShoulderLeft"),
    "shouldercentre_shoulder_R": ("ShoulderCenter", "ShoulderRight"),
    "hipcentre_hip_L": ("HipCenter", "HipLeft"),
    "hipcentre_hip_R": ("HipCenter", "HipRight"),
}
BONE_LR = [
    ("shoulder_elbow_L", "shoulder_elbow_R"),
    ("elbow_wrist_L", "elbow_wrist_R"),
    ("hip_knee_L", "hip_knee_R"),
    ("knee_ankle_L", "knee_ankle_R"),
    ("shouldercentre_shoulder_L", "shouldercentre_shoulder_R"),
    ("hipcentre_hip_L", "hipcentre_hip_R"),
]
JITTER_PAIRS = [
    ("ShoulderLeft", "ShoulderRight"),
    ("HipLeft", "HipRight"),
    ("ElbowLeft", "ElbowRight"),
    ("KneeLeft", "KneeRight"),
    ("ShoulderLeft", "ElbowLeft"),
    ("ShoulderRight", "ElbowRight"),
    ("ShoulderCenter", "ShoulderLeft"),
    ("ShoulderCenter", "ShoulderRight"),
    ("ShoulderCenter", "Head"),
    ("HipCenter", "HipLeft"),
    ("HipLeft", "KneeLeft"),
    ("HipCenter", "ShoulderCenter"),
]
TORSO_JOINTS = ["Head", "ShoulderCenter", "Spine", "ShoulderLeft", "ShoulderRight",
                "HipLeft", "HipRight"]
SERIES_BONES = ["shoulder_spread", "hip_spread", "shouldercentre_head", "shouldercentre_spine",
                "shoulder_elbow_L", "shoulder_elbow_R", "hip_knee_L", "hip_knee_R"]
ACF_LAGS = (1, 2, 4, 8, 15)


def load(directory):
    """{(subject, repetition): (frame numbers [n], joints [n, 20, 3] in mm)}."""
    out = {}
    for path in sorted(glob.glob(os.path.join(directory, "joints_s*_e*.txt"))):
        m = re.search(r"joints_s(\d+)_e(\d+)\.txt$", path)
        if not m:
            continue
        rows = []
        with open(path) as f:
            for line in f:
                v = line.split()
                if len(v) == 61:
                    rows.append([float(x) for x in v])
        a = np.array(rows)
        out[(int(m.group(1)), int(m.group(2)))] = (a[:, 0], a[:, 1:].reshape(-1, 20, 3) * 1000.0)
    return out


def chi2_quantile(p, k):
    """Wilson-Hilferty approximation of the chi-square quantile (no scipy)."""
    z = {0.05: -1.6448536, 0.95: 1.6448536}[p]
    return k * (1 - 2 / (9 * k) + z * math.sqrt(2 / (9 * k))) ** 3


def cv(values):
    """SD/mean in % (ddof=1) with a normal-theory 90 % interval (chi-square on the SD)."""
    v = np.asarray(values, float)
    n = len(v)
    c = float(np.std(v, ddof=1) / np.mean(v))
    lo = c * math.sqrt((n - 1) / chi2_quantile(0.95, n - 1))
    hi = c * math.sqrt((n - 1) / chi2_quantile(0.05, n - 1))
    return {"cv_pct": round(100 * c, 2), "ci90_pct": [round(100 * lo, 2), round(100 * hi, 2)]}


def corr(a, b):
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    if len(a) < 3 or np.std(a) == 0 or np.std(b) == 0:
        return None
    return round(float(np.corrcoef(a, b)[0, 1]), 3)


def residual_operator(h):
    """w such that w . x[i-h..i+h] is x[i] minus a quadratic fitted to the window."""
    k = np.arange(-h, h + 1, dtype=float)
    a = np.vstack([np.ones_like(k), k, k * k]).T
    return (np.eye(2 * h + 1) - a @ np.linalg.pinv(a))[h]


def ar1_residual_lag1(w, phi):
    """Lag-1 autocorrelation of w applied to AR(1) noise with coefficient phi."""
    n = np.arange(len(w))
    g0 = w @ (phi ** np.abs(np.subtract.outer(n, n))) @ w
    g1 = w @ (phi ** np.abs(np.subtract.outer(n, n + 1))) @ w
    return float(g1 / g0)


def body_frame(x):
    """Rows: lateral (towards the subject's left), up, forward unit vectors of one frame."""
    up = x[J["ShoulderCenter"]] - x[J["HipCenter"]]
    up = up / np.linalg.norm(up)
    lat = (x[J["ShoulderLeft"]] - x[J["ShoulderRight"]]) + (x[J["HipLeft"]] - x[J["HipRight"]])
    lat = lat - up * (lat @ up)
    lat = lat / np.linalg.norm(lat)
    return np.vstack([lat, up, np.cross(lat, up)])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("directory")
    ap.add_argument("--counter-hz", type=float, default=30.0,
                    help="rate of the files' frame-number counter (Kinect v1: 30 Hz)")
    ap.add_argument("--half-window", type=int, default=4, help="jitter window = 2h+1 samples")
    ap.add_argument("--max-gap", type=float, default=12,
                    help="largest frame-number step inside a window or run")
    ap.add_argument("--still-speed", type=float, default=0.05,
                    help="still window: every joint's linear-fit speed below this, m/s")
    ap.add_argument("--min-depth", type=float, default=1.5, help="standing frames: HipCenter z >= this, m")
    ap.add_argument("--max-depth", type=float, default=3.5, help="standing frames: HipCenter z <= this, m")
    ap.add_argument("--upright", type=float, default=0.92,
                    help="standing frames: head-over-ankle height >= this x the subject's 95th percentile")
    ap.add_argument("--min-run", type=int, default=40, help="shortest standing run for the ACF, samples")
    args = ap.parse_args()

    data = load(args.directory)
    if not data:
        sys.exit("no joints_sXX_eYY.txt files in " + args.directory)
    subjects = sorted({s for s, _ in data})
    sessions = sorted(data)
    h = args.half_window
    win = 2 * h + 1
    w = residual_operator(h)
    wnorm = float(np.sqrt(w @ w))
    out = {"input": {"files": ["joints_s%02d_e%02d.txt" % k for k in sessions],
                     "subjects": len(subjects), "samples": int(sum(len(t) for t, _ in data.values()))}}

    # ---------------- sampling ----------------
    steps = np.concatenate([np.diff(t) for t, _ in data.values()])
    span = sum(t[-1] - t[0] for t, _ in data.values())
    nint = sum(len(t) - 1 for t, _ in data.values())
    eff_hz = args.counter_hz * nint / span
    out["sampling"] = {
        "frame_number_step_fraction": {str(k): round(float(np.mean(steps == k)), 3) for k in (0, 2, 4, 6, 8)},
        "frame_number_step_gt8_fraction": round(float(np.mean(steps > 8)), 4),
        "frame_number_step_median": float(np.median(steps)),
        "counter_hz_assumed": args.counter_hz,
        "effective_sample_rate_hz": round(float(eff_hz), 2),
        "sample_interval_s": round(float(1 / eff_hz), 3),
    }

    # ---------------- standing frames ----------------
    standing = {}
    for s in subjects:
        hts = {}
        for key in sessions:
            if key[0] == s:
                x = data[key][1]
                hts[key] = x[:, J["Head"], 1] - 0.5 * (x[:, J["AnkleLeft"], 1] + x[:, J["AnkleRight"], 1])
        p95 = np.percentile(np.concatenate(list(hts.values())), 95)
        for key, ht in hts.items():
            z = data[key][1][:, J["HipCenter"], 2] / 1000.0
            standing[key] = (ht >= args.upright * p95) & (z >= args.min_depth) & (z <= args.max_depth)
    out["standing_frames"] = {
        "rule": "HipCenter z in [%.1f, %.1f] m and head-over-ankle height >= %.2f x the subject's 95th percentile"
                % (args.min_depth, args.max_depth, args.upright),
        "per_subject": {"s%02d" % s: int(sum(standing[k].sum() for k in sessions if k[0] == s)) for s in subjects},
        "total": int(sum(v.sum() for v in standing.values()))}

    # ---------------- per-person bone lengths ----------------
    def lengths_of(x):
        L = {b: float(np.mean(np.linalg.norm(x[:, J[a]] - x[:, J[c]], axis=1))) for b, (a, c) in BONES.items()}
        legs = 0.5 * (L["hip_knee_L"] + L["knee_ankle_L"] + L["hip_knee_R"] + L["knee_ankle_R"])
        L["chain_height"] = L["shouldercentre_head"] + L["shouldercentre_spine"] + L["spine_hipcentre"] + legs
        ank = 0.5 * (x[:, J["AnkleLeft"]] + x[:, J["AnkleRight"]])
        L["head_ankle"] = float(np.mean(np.linalg.norm(x[:, J["Head"]] - ank, axis=1)))
        return L

    def torso_pos(x):
        pos = np.zeros((len(TORSO_JOINTS), 3))
        for f in x:
            pos += (f[[J[n] for n in TORSO_JOINTS]] - f[J["HipCenter"]]) @ body_frame(f).T
        return pos / len(x)

    per_subject, per_session, pos_subject, pos_session = {}, {}, {}, {}
    for s in subjects:
        keys = [k for k in sessions if k[0] == s]
        xs = np.concatenate([data[k][1][standing[k]] for k in keys])
        per_subject[s] = lengths_of(xs)
        pos_subject[s] = torso_pos(xs)
        for k in keys:
            xk = data[k][1][standing[k]]
            per_session[k] = lengths_of(xk)
            pos_session[k] = torso_pos(xk)

    names = list(BONES) + ["chain_height", "head_ankle"]
    col = {b: np.array([per_subject[s][b] for s in subjects]) for b in names}
    size = col["chain_height"]
    two = [s for s in subjects if (s, 1) in per_session and (s, 2) in per_session]
    bones = {}
    for b in names:
        e = {"mean_mm": round(float(col[b].mean()), 1),
             "sd_mm": round(float(np.std(col[b], ddof=1)), 1),
             "raw": cv(col[b])}
        if b != "chain_height":
            r = col[b] / size
            e["per_chain_height"] = cv(r)
            e["sd_mm_size_removed"] = round(float(np.std(r * size.mean(), ddof=1)), 1)
        d = np.array([per_session[(s, 1)][b] - per_session[(s, 2)][b] for s in two])
        e["session_sd_mm"] = round(float(np.sqrt(np.mean(d ** 2) / 2)), 1)
        bones[b] = e
    out["bones_across_subjects"] = bones
    out["bones_note"] = ("per subject: mean over standing frames of both sessions; sd/cv across the %d subjects "
                         "(ddof=1, 90%% normal-theory interval); size removed = divided by the subject's "
                         "chain height (head-SC + SC-spine + spine-HC + mean leg hip-knee-ankle); session_sd = "
                         "sqrt(mean((e01-e02)^2)/2), the same person tracked twice" % len(subjects))
    out["per_subject_mm"] = {"s%02d" % s: {b: round(per_subject[s][b], 1) for b in names} for s in subjects}
    sp = col["shoulder_spread"]
    out["shoulder_spread"] = {
        "mean_mm": round(float(sp.mean()), 1),
        "raw": cv(sp),
        "per_hip_spread": dict(mean=round(float(np.mean(sp / col["hip_spread"])), 3), **cv(sp / col["hip_spread"])),
        "per_head_ankle": dict(mean=round(float(np.mean(sp / col["head_ankle"])), 3), **cv(sp / col["head_ankle"])),
        "per_chain_height": dict(mean=round(float(np.mean(sp / size)), 3), **cv(sp / size)),
        "corr_shoulder_vs_hip_spread_size_removed": corr(sp / size, col["hip_spread"] / size),
    }
    out["bone_left_right_corr_size_removed"] = {
        a[:-2]: corr(col[a] / size, col[b] / size) for a, b in BONE_LR}

    # per-person constant offsets of torso joints, body frame, scaled to the mean chain height
    scale = {s: size.mean() / per_subject[s]["chain_height"] for s in subjects}
    P = np.array([pos_subject[s] * scale[s] for s in subjects])
    dev = P - P.mean(axis=0)
    sdiff = np.array([(pos_session[(s, 1)] - pos_session[(s, 2)]) * scale[s] for s in two])
    iL, iR = TORSO_JOINTS.index("ShoulderLeft"), TORSO_JOINTS.index("ShoulderRight")
    hL, hR = TORSO_JOINTS.index("HipLeft"), TORSO_JOINTS.index("HipRight")
    ax3 = ("lateral", "up", "forward")
    out["per_person_offsets"] = {
        "frame": "body frame per frame: origin HipCenter, up = HipCenter->ShoulderCenter, lateral = "
                 "(SL-SR)+(HL-HR) made orthogonal to up, forward = lateral x up; each subject scaled to "
                 "the mean chain height",
        "between_subject_sd_mm": {n: {a: round(float(np.std(dev[:, k, i], ddof=1)), 1) for i, a in enumerate(ax3)}
                                  for k, n in enumerate(TORSO_JOINTS)},
        "session_sd_mm": {n: {a: round(float(np.sqrt(np.mean(sdiff[:, k, i] ** 2) / 2)), 1)
                              for i, a in enumerate(ax3)} for k, n in enumerate(TORSO_JOINTS)},
        "left_right_corr": {
            "shoulder_outward": corr(dev[:, iL, 0], -dev[:, iR, 0]),
            "shoulder_up": corr(dev[:, iL, 1], dev[:, iR, 1]),
            "shoulder_forward": corr(dev[:, iL, 2], dev[:, iR, 2]),
            "hip_outward": corr(dev[:, hL, 0], -dev[:, hR, 0]),
            "hip_up": corr(dev[:, hL, 1], dev[:, hR, 1]),
            "hip_forward": corr(dev[:, hL, 2], dev[:, hR, 2]),
        },
    }

    # ---------------- still windows: per-frame jitter ----------------
    def still_windows(still_speed):
        res, sres, dvar, sdv, depth, lagp, per_subj, bone_c = [], [], [], [], [], [], {}, []
        k = np.arange(-h, h + 1, dtype=float)
        a_lin = np.vstack([np.ones(win), k]).T
        for key in sessions:
            t, x = data[key]
            sprd = np.linalg.norm(x[:, J["ShoulderLeft"]] - x[:, J["ShoulderRight"]], axis=1)
            prev = None
            for i in range(h, len(t) - h):
                tt = t[i - h:i + h + 1]
                if np.max(np.diff(tt)) > args.max_gap or tt[-1] == tt[0] or not standing[key][i]:
                    continue
                y = x[i - h:i + h + 1].reshape(win, -1)
                a1 = np.vstack([np.ones(win), (tt - tt.mean()) / args.counter_hz]).T
                slope = np.linalg.lstsq(a1, y, rcond=None)[0][1]
                if (np.linalg.norm(slope.reshape(20, 3), axis=1) / 1000.0).max() >= still_speed:
                    continue
                res.append((w @ y).reshape(20, 3))
                sres.append(float(w @ sprd[i - h:i + h + 1]))
                r = y - a_lin @ np.linalg.lstsq(a_lin, y, rcond=None)[0]
                dvar.append((r ** 2).sum(axis=0).reshape(20, 3) / (win - 2))
                rs = sprd[i - h:i + h + 1]
                rs = rs - a_lin @ np.linalg.lstsq(a_lin, rs, rcond=None)[0]
                sdv.append(float((rs ** 2).sum() / (win - 2)))
                depth.append(float(x[i, J["HipCenter"], 2]))
                per_subj[key[0]] = per_subj.get(key[0], 0) + 1
                bone_c.append((key[0], {b: float(np.linalg.norm(x[i, J[p]] - x[i, J[q]]))
                                        for b, (p, q) in BONES.items()}))
                if prev == i - 1:
                    lagp.append((len(res) - 2, len(res) - 1))
                prev = i
        return (np.array(res), np.array(sres), np.array(dvar), np.array(sdv), np.array(depth),
                np.array(lagp, dtype=int).reshape(-1, 2), per_subj, bone_c)

    tj = [J[n] for n in TORSO_JOINTS]

    def summarise(still_speed, full):
        res, sres, dvar, sdv, depth, li, per_subj, bone_c = still_windows(still_speed)
        sd = res.std(axis=0) / wnorm
        wander = np.sqrt(dvar.mean(axis=0))
        s = {"still_speed_m_s": still_speed, "windows": int(len(res)),
             "jitter_sd_mm_torso_mean_xyz": [round(float(v), 2) for v in sd[tj].mean(0)],
             "wander_sd_mm_torso_mean_xyz": [round(float(v), 2) for v in wander[tj].mean(0)],
             "shoulder_spread_jitter_sd_mm": round(float(sres.std() / wnorm), 2),
             "shoulder_spread_wander_sd_mm": round(float(np.sqrt(sdv.mean())), 2)}
        if not full:
            return s
        # within-subject spread of bone lengths across still windows (episode-to-episode)
        within = {}
        for b in SERIES_BONES:
            devs = []
            for subj in per_subj:
                v = np.array([c[b] for q, c in bone_c if q == subj])
                if len(v) >= 2:
                    devs.append(v - v.mean())
            within[b] = round(float(np.sqrt(np.mean(np.concatenate(devs) ** 2))), 1)
        lag1 = {n: [corr(res[li[:, 0], J[n], i], res[li[:, 1], J[n], i]) for i in range(3)] for n in JOINTS}
        s.update({
            "windows_per_subject": {"s%02d" % q: c for q, c in sorted(per_subj.items())},
            "consecutive_window_pairs": int(len(li)),
            "hipcentre_depth_m": {"median": round(float(np.median(depth)) / 1000, 2),
                                  "p10": round(float(np.percentile(depth, 10)) / 1000, 2),
                                  "p90": round(float(np.percentile(depth, 90)) / 1000, 2)},
            "jitter_sd_mm_xyz": {n: [round(float(v), 2) for v in sd[J[n]]] for n in JOINTS},
            "wander_sd_mm_xyz": {n: [round(float(v), 2) for v in wander[J[n]]] for n in JOINTS},
            "jitter_corr_xyz": {"%s-%s" % (a, b): [corr(res[:, J[a], i], res[:, J[b], i]) for i in range(3)]
                                for a, b in JITTER_PAIRS},
            "residual_lag1_autocorr_xyz": lag1,
            "residual_lag1_autocorr_torso_mean": round(float(np.nanmean(
                [v for n in TORSO_JOINTS for v in lag1[n] if v is not None])), 3),
            "residual_lag1_autocorr_if_white": round(ar1_residual_lag1(w, 0.0), 3),
            "residual_lag1_autocorr_max_any_ar1": round(max(ar1_residual_lag1(w, p) for p in np.linspace(0, 0.999, 200)), 3),
            "shoulder_spread_residual_lag1_autocorr": corr(sres[li[:, 0]], sres[li[:, 1]]),
            "bone_sd_mm_across_still_windows_within_subject": within,
        })
        return s

    out["jitter"] = summarise(args.still_speed, True)
    out["jitter"]["method"] = (
        "still window: %d consecutive standing samples, frame-number steps <= %g, every joint's linear-fit "
        "speed < still_speed; jitter = centre sample minus a quadratic fitted to the window (sample index), "
        "SD divided by |w| = %.3f (white-noise equivalent); wander = RMS deviation about a linear fit to the "
        "window; x, y, z are the camera's axes (z = depth)" % (win, args.max_gap, wnorm))
    out["jitter_sensitivity"] = [summarise(v, False) for v in (0.03, 0.05, 0.1, 0.2)]

    # ---------------- standing runs: bone-length time series ----------------
    series = {}
    for b in SERIES_BONES:
        p, q = BONES[b]
        num = {k: 0.0 for k in ACF_LAGS}
        den = 0.0
        dev_all, res_all = [], []
        for key in sessions:
            t, x = data[key]
            L = np.linalg.norm(x[:, J[p]] - x[:, J[q]], axis=1)
            idx = np.where(standing[key])[0]
            if len(idx) == 0:
                continue
            cut = np.where((np.diff(idx) > 1) | (np.diff(t[idx]) > args.max_gap))[0] + 1
            for run in np.split(idx, cut):
                if len(run) < args.min_run:
                    continue
                y = L[run] - L[run].mean()
                dev_all.append(y)
                den += float(y @ y)
                for k in ACF_LAGS:
                    num[k] += float(y[:-k] @ y[k:])
                res_all.append(np.convolve(L[run], w[::-1], mode="valid"))
        acf = {k: num[k] / den for k in ACF_LAGS}
        lags_s = np.array(ACF_LAGS) / eff_hz
        vals = np.array([acf[k] for k in ACF_LAGS])
        okv = vals > 0.05
        tau = float(-np.sum(lags_s[okv] ** 2) / np.sum(lags_s[okv] * np.log(vals[okv])))
        runs_n, runs_samples = len(dev_all), sum(len(y) for y in dev_all)
        series[b] = {
            "sd_mm_about_run_mean": round(float(np.sqrt(den / sum(len(y) for y in dev_all))), 1),
            "jitter_sd_mm": round(float(np.concatenate(res_all).std() / wnorm), 2),
            "acf": {"%d (%.2f s)" % (k, k / eff_hz): round(acf[k], 3) for k in ACF_LAGS},
            "tau_s_exponential_fit": round(tau, 2),
            "ar1_phi_at_30hz": round(math.exp(-1 / (30.0 * tau)), 4),
        }
    out["standing_runs"] = {
        "method": "contiguous standing runs >= %d samples (frame steps <= %g); deviation of each bone length "
                  "from its run mean; ACF pooled over runs; tau from a least-squares fit of exp(-lag/tau) "
                  "to lags with ACF > 0.05; includes the subjects' own arm/leg actions" % (args.min_run, args.max_gap),
        "runs": runs_n,
        "runs_samples": int(runs_samples),
        "bones": series,
    }
    json.dump(out, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
