"""Each registered law's gains, their units and ranges, read from the classes themselves.

``fixedtime-robot laws [LAW]`` prints them from here, so it lists every law's gains as its
constructor documents them (Google-style ``Args:``) and cannot drift; the ``--gain`` help is
one line that points at it.

>>> print(gain_help())                                 # doctest: +SKIP
"""

from __future__ import annotations

import inspect
import re

from .registry import CONTROLLERS

__all__ = ["law_gains", "gain_help"]

#: constructor keywords that are not gains: the model, the bounds and the period
NOT_GAINS = frozenset({"nominal", "m1", "m2", "b0", "b1", "b2", "c", "D", "beta_M", "beta_C",
                       "beta_g", "beta_d", "mu1", "mu2", "M_d", "nu", "dt", "lam_inv"})


#: units for gains whose docstring does not give them (s is in rad/s, e in rad)
UNITS = {"K0": "[N m (s/rad)^r]", "K1": "[rad^(1-alpha)/s]", "K2": "[rad^(1-beta)/s]",
         "alpha": "[-]", "beta": "[-]", "r": "[-]", "delta": "[rad]", "kappa": "[-]",
         "phi": "[units of s, rad/s]", "phi_min": "[units of s, rad/s]", "m": "[-]",
         "n": "[-]", "Gamma1": "[-]", "Gamma2": "[-]", "k1": "[rad/s^2]", "k2": "[1/s]",
         "kappa_omega": "[-]", "scaled": "[-]", "tuning": "[-]"}


def _args_section(doc: str) -> dict[str, str]:
    """name -> one-line description from a Google-style ``Args:`` section."""
    out: dict[str, str] = {}
    lines = inspect.cleandoc(doc or "").splitlines()
    try:
        start = next(i for i, ln in enumerate(lines) if ln.strip() == "Args:")
    except StopIteration:
        return out
    name = None
    for ln in lines[start + 1:]:
        if ln and not ln.startswith(" "):
            break  # the next section
        m = re.match(r"^ {4}\**(\w+): (.*)$", ln)
        if m:
            name = m.group(1)
            out[name] = m.group(2).strip()
        elif name and ln.strip():
            out[name] += " " + ln.strip()
    return out


def _plain(text: str) -> str:
    """Strip reStructuredText math and literals to plain text."""
    text = re.sub(r":(?:math|data|attr|class|func|meth):`~?([^`]*)`", r"\1", text)
    text = text.replace("``", "").replace("\\", "")
    for a, b in (("operatorname{diag}", "diag "), ("operatorname{Sig}", "Sig"),
                 ("varphi", "phi"), (" le ", " <= "), ("hat M", "M_hat")):
        text = text.replace(a, b)
    text = re.sub(r",(?=[(\w])", " ", text)  # LaTeX thin spaces
    return " ".join(text.split())


def law_gains(name: str) -> list[tuple[str, object, str]]:
    """The gains of one registered law.

    Args:
        name: registry name.

    Returns:
        ``(gain, default, description with units and range)`` in constructor order.

    Raises:
        KeyError: an unknown law.
    """
    cls = CONTROLLERS[name]
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):  # a subclass's Args override its base's
        docs.update(_args_section(klass.__dict__.get("__doc__") or ""))
    out = []
    for p in cls.gain_parameters():
        if p.name in ("self",) or p.name in NOT_GAINS or p.kind is not p.KEYWORD_ONLY:
            continue
        default = None if p.default is inspect.Parameter.empty else p.default
        doc = _plain(docs.get(p.name, ""))
        if "[" not in doc and p.name in UNITS:
            doc = f"{doc.rstrip('.')} {UNITS[p.name]}"
        out.append((p.name, default, doc))
    # keywords of from_bounds that place the gains (e.g. tuning, kappa_omega): --gain takes
    # them too, since every command builds the law with from_bounds
    fb = cls.from_bounds
    fb_docs = _args_section(fb.__doc__ or "")
    for p in inspect.signature(fb).parameters.values():
        if p.kind is p.KEYWORD_ONLY and p.name not in NOT_GAINS and p.name in fb_docs:
            doc = _plain(fb_docs[p.name])
            if "[" not in doc and p.name in UNITS:
                doc = f"{doc.rstrip('.')} {UNITS[p.name]}"
            out.append((p.name, p.default, f"{doc.rstrip('.')} (placing the gains)"))
    return out


def gain_help() -> str:
    """The ``--gain`` help: one line, pointing at ``fixedtime-robot laws LAW`` for each law's
    gains, defaults, units and ranges (:func:`law_gains`).

    Returns:
        Text (``%`` escaped for argparse).
    """
    return ("override a gain: NAME=VALUE, repeatable (e.g. K0=5,4 or phi=auto; a diagonal gain "
            "takes one value or a comma list per joint); `fixedtime-robot laws LAW` lists each "
            "law's gains and defaults").replace("%", "%%")
