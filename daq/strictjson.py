"""Strict JSON for ``--json`` outputs: no NaN or Infinity (which many readers refuse).

A non-finite number becomes null, and the reason goes into the output's ``problems``
(a list, made if missing), naming the field: ``"end_estimate[0]: NaN, not a number:
null"``. A list of outputs gets each its own problems.
"""

from __future__ import annotations

import json
import math

import numpy as np


def _clean(obj, path: str, reasons: list[str]):
    if isinstance(obj, dict):
        return {k: _clean(v, f"{path}.{k}" if path else str(k), reasons) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v, f"{path}[{i}]", reasons) for i, v in enumerate(obj)]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist(), path, reasons)
    if isinstance(obj, (float, np.floating)) and not math.isfinite(obj):
        what = "NaN, not a number" if math.isnan(obj) else f"{float(obj)}, not finite"
        reasons.append(f"{path}: {what}: null")
        return None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    return obj


def strict(obj):
    """``obj`` with every non-finite number null and its reason in ``problems``."""
    if isinstance(obj, list) and all(isinstance(o, dict) for o in obj):
        return [strict(o) for o in obj]
    reasons: list[str] = []
    out = _clean(obj, "", reasons)
    if reasons:
        if not isinstance(out, dict):
            return {"value": out, "problems": reasons}
        out["problems"] = list(out.get("problems") or []) + reasons
    return out


def dumps(obj, **kw) -> str:
    """``json.dumps`` of ``strict(obj)``, refusing NaN outright (a bug if one is left)."""
    return json.dumps(strict(obj), allow_nan=False, **kw)
