"""Bad command lines for the fuzz suite (tests/test_fuzz.py): bad values, options a
controller file fixes, special files as inputs, and a FIFO, a character device and symlinks to
them as outputs (``@name`` is a path in the fixture directory)."""

from __future__ import annotations

from pathlib import Path

from fuzz_inputs import SPECIAL_INPUTS
from hypothesis import strategies as st

RUN_BAD = [
    ("--gain", ["K0=abc", "K0=nan", "K0=inf", "K0=-1", "K0=5 4", "alpha=2", "alpha=nan",
                "beta=0", "k=-1", "K1=1e400", "phi=-1", "phi=wide", "delta=-1", "K0=1,,x",
                "K0", "=5"]),
    ("--q0", ["a,b", "nan,nan", "inf,0", "1", "1,2,3", "", ",", "1e400,0"]),
    ("--dt", ["0", "-1", "nan", "inf", "x", ""]),
    ("--substeps", ["0", "-1", "1.5", "x"]),
    ("--duration", ["0", "-1", "nan", "inf", "1e9", "x"]),
    ("--max-error", ["-1", "0", "nan", "-inf", "x"]),
    ("--mass-scale", ["0", "-1", "nan", "inf"]),
    ("--mass-uncertainty", ["1.5", "-0.1", "nan", "inf", "x"]),
    ("--scenario", ["paper-Z", "x", ""]),
    ("--bounds", ["/no/such.json", "@list.json", "@null.json", "@file"]),
    ("--armature", ["x", "-1", "nan", "1,2,3", "inf"]),
    ("--lock", ["nojoint", ""]),
    ("--phi", ["wide", "-1", "nan", "inf"]),
    ("--seed", ["x", "1.5", "-1"]),
    ("--bogus", ["1"]),
    ("--substeps", ["1000000000", "10001"]),
    ("--lock", [["joint1", "--lock", "joint1"]]),
    ("--disturbance", ["constant:nan", "constant:inf", "constant:1e400", "sine:nan,3",
                       "sine:1,1e400", "constant:", "@pipe.csv", "@zero.csv", "@link-fifo"]),
    ("--controller-file", [*SPECIAL_INPUTS, "@pipe.json", "@zero.json",
                           ["@controller.json", "--dt", "0.002"],
                           ["@controller.json", "--gain", "K0=3"],
                           ["@controller.json", "--phi", "0.1"],
                           ["@controller.json", "--mass-scale", "0.9"]]),
    ("--bounds", ["@pipe.json", "@zero.json", "@link-chr", "@loop-a", "@res"]),
    ("--realism", ["@pipe.json", "@pipe.toml", "@zero.json", "@zero.toml"]),
    ("--reference", ["@pipe.csv", "@zero.csv", "@link-fifo", "@loop-a", "@res"]),
    ("--realism-set", ["delay=abc", "delay=-1", "delay=1e300", "dac_bits=x", "viscous=nan",
                       "velocity=3", "bogus=1", "x"]),
]
#: output targets that are not results: each must be refused, and still be what it was
SPECIALS_OUT = ["@fifo", "@chr", "@link-chr", "@link-fifo", "@loop-a"]
BAD = {
    "simulate": [*RUN_BAD, ("--law", ["pid", "x", "", ["tsmc", "--controller-file",
                                                        "@controller.json"]]),
                 ("--out", ["@file", *SPECIALS_OUT]), ("--html", SPECIALS_OUT)],
    "compare": [*RUN_BAD, ("--laws", ["pid", "fixed-tsmc,x"]),
                ("--out", ["@file", *SPECIALS_OUT])],
    "design": [("--out", SPECIALS_OUT), ("--T", ["0", "-1", "nan", "x"]),
               ("--controller-file", SPECIAL_INPUTS), ("--lock", [["joint1", "--lock",
                                                                   "joint1"]])],
    "bounds": [("--bound-samples", ["0", "-1", "x"]), ("--holdout", ["-1", "x"]),
               ("--margin", ["-1", "nan", "inf"]), ("--disturbance-bound", ["-1", "nan"]),
               ("--gain", ["foo=2", "K0=abc", "n=3", "K0=5 4", "auto=1"]),
               ("--json", ["@res", *SPECIALS_OUT]), ("--mass-uncertainty", ["1.5", "nan"]),
               ("--preconditioner", ["x"]), ("--controller-file", SPECIAL_INPUTS)],
    "info": [("--bound-samples", ["0", "-5", "x"]), ("--armature", ["x", "-1"]),
             ("--lock", ["no", ["joint1", "--lock", "joint1"]]), ("--seed", ["-1"])],
    "play": [("--fps", ["0", "-1", "nan", "1000", "x"]), ("--seconds", ["0", "-1", "nan"]),
             ("--meshes", ["x"]), ("--html", ["@res", *SPECIALS_OUT]),
             ("--controller-file", SPECIAL_INPUTS)],
    "campaign": [("--error-scales", ["nan", "inf", "-1", "0", "x", "", "1,,nan"]),
                 ("--initial-conditions", ["0"]), ("--hold", ["-1", "nan"]),
                 ("--workers", ["0", "-1", "100000"]),
                 ("--chunk", ["0"]), ("--duration", ["0", "nan"]), ("--dt", ["0", "inf"]),
                 ("--saturation", ["x"]), ("--scheduler", ["tcp://127.0.0.1:9", "nonsense"]),
                 ("--laws", ["pid", ""]), ("--out", ["@file", *SPECIALS_OUT]),
                 ("--scenario", ["x"])],
    "reproduce": [("--out", SPECIALS_OUT), ("--realism", ["@pipe.json", "x"])],
}
BASE_ARGS = {
    "simulate": ["--duration", "0.01", "--no-plot"],
    "compare": ["--duration", "0.01"],
    "bounds": ["--bound-samples", "64", "--holdout", "0"],
    "info": ["--bound-samples", "16"],
    "play": [],
    "campaign": ["--initial-conditions", "2", "--duration", "0.05", "--error-scales", "1",
                 "--laws", "fixed-tsmc", "--saturation", "off", "--workers", "1",
                 "--no-progress"],
    "design": ["--T", "5", "--bound-samples", "64", "--out", "@design.json"],
    "reproduce": [],
}
robot_names = st.one_of(st.sampled_from(["/no/such.urdf", "@bad.urdf", "@res", "@file",
                                         "@pipe.urdf", "@zero.urdf", "@loop-a", "@fifo"]),
                        st.text(st.characters(blacklist_categories=("Cs",),
                                              blacklist_characters="\x00/"), max_size=12)
                        .map(lambda t: f"nobot-{t}"))


@st.composite
def bad_argv(draw, d: Path) -> list[str]:
    cmd = draw(st.sampled_from(sorted(BAD)))
    base = list(BASE_ARGS[cmd])
    if cmd == "play":
        head = [str(d / "nothing-here") if draw(st.booleans()) else str(d / "res")]
    else:
        head = [] if cmd == "reproduce" else ["su2020_2dof"]
    if cmd not in ("play", "reproduce") and draw(st.integers(0, 5)) == 0:
        head = [draw(robot_names)]  # a bad robot, with otherwise good options
        bad = []
    else:
        flag, values = draw(st.sampled_from(BAD[cmd]))
        v = draw(st.sampled_from(values))
        bad = [flag, *(v if isinstance(v, list) else [v])]
        if flag in base:  # argparse keeps the last value: drop the good one
            i = base.index(flag)
            del base[i:i + 2]
    if cmd in ("simulate", "compare", "campaign") and "--out" not in bad:
        base += ["--out", str(d / "out")]
    if cmd == "bounds" and "--json" not in bad:
        base += ["--json", str(d / "b.json")]
    if cmd == "play" and "--html" not in bad and head[0].endswith("res"):
        bad = bad or ["--fps", "0"]
    argv = [cmd, *head, *base, *bad]
    return [str(d / a[1:]) if a.startswith("@") else a for a in argv]


def check_cli_reply(reply: dict, argv: list[str]) -> None:
    assert reply["outcome"] == "exit", (reply, argv)
    err = reply["stderr"].strip().splitlines()
    assert reply["code"] == 2, (reply, argv)
    assert "Traceback" not in reply["stderr"], (reply, argv)
    errors = [ln for ln in err if ln.startswith("fixedtime-robot: error: ")]
    assert len(errors) == 1 and all(ln.startswith("fixedtime-robot: ") for ln in err), \
        (reply, argv)
