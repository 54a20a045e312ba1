"""Mutated URDFs for the fuzz suite (tests/test_fuzz.py): a valid arm's URDF with values,
missing elements, structure, its extensions and raw XML changed."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from hypothesis import strategies as st

BASE = """<?xml version="1.0"?>
<robot name="fuzz">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.1" rpy="0 0 0"/><mass value="2"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0 0 0.05" rpy="0 0 0"/><mass value="0.5"/>
    <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.002"/></inertial></link>
  <link name="tool"><inertial><origin xyz="0 0 0.02" rpy="0 0 0"/><mass value="0.2"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="50" velocity="3"/></joint>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit effort="30" velocity="3"/></joint>
  <joint name="j3" type="prismatic"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.3" effort="100" velocity="1"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="l3"/><child link="tool"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/></joint>
</robot>
"""
LINKS = ["base", "l1", "l2", "l3", "tool"]
JOINTS = ["j1", "j2", "j3", "tool_joint"]

# (element path below a link or joint, attribute)
VALUE_SITES = [
    ("link", "inertial/mass", "value"), ("link", "inertial/origin", "xyz"),
    ("link", "inertial/origin", "rpy"),
    *[("link", "inertial/inertia", k) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")],
    ("joint", "origin", "xyz"), ("joint", "origin", "rpy"), ("joint", "axis", "xyz"),
    *[("joint", "limit", k) for k in ("lower", "upper", "effort", "velocity")],
]
NUMBERS = ["nan", "-nan", "inf", "-inf", "-1", "0", "-0", "1e12", "1e-12", "1e309", "-1e12",
           "heavy", "", " ", "1 2", "1 2 3 4", "0 0 0", "1,2,3", "0x10", "1e", "+5", "3.5",
           "1_000", " 2 ", "2abc", "1e300", "1e200", "down", "0 -9.81", "0 0 nan"]
value = st.one_of(st.sampled_from(NUMBERS),
                  st.floats(allow_nan=True, allow_infinity=True).map(repr),
                  st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3)
                  .map(lambda v: " ".join(map(repr, v))))

LINK_PARTS = ["whole", "inertial", "inertial/mass", "inertial/inertia", "inertial/origin"]
JOINT_PARTS = ["whole", "origin", "axis", "limit", "parent", "child"]
JOINT_TYPES = ["floating", "planar", "fixed", "bogus", "continuous", "prismatic", "revolute", ""]


def find(root: ET.Element, kind: str, name: str) -> ET.Element | None:
    return next((e for e in root.findall(kind) if e.get("name") == name), None)


@st.composite
def mutation(draw) -> tuple:
    kind = draw(st.sampled_from(["value", "value", "value", "remove", "structure", "raw",
                                 "extension"]))
    if kind == "extension":  # fixedtime:gravity, drake:rotor_inertia and drake:gear_ratio
        return ("extension", draw(st.sampled_from(["gravity", "rotor", "gear"])),
                draw(st.sampled_from(JOINTS[:3])), draw(value))
    if kind == "value":
        site = draw(st.sampled_from(VALUE_SITES))
        owner = draw(st.sampled_from(LINKS[1:] if site[0] == "link" else JOINTS))
        return ("value", site, owner, draw(value))
    if kind == "remove":
        owner = draw(st.sampled_from(LINKS + JOINTS))
        return ("remove", owner, draw(st.sampled_from(
            LINK_PARTS if owner in LINKS else JOINT_PARTS)))
    if kind == "structure":
        what = draw(st.sampled_from(["loop", "type", "mimic", "dup-link", "dup-joint",
                                     "dangling", "second-root", "self", "root-tag"]))
        return ("structure", what, draw(st.sampled_from(LINKS)), draw(st.sampled_from(JOINTS)),
                draw(st.sampled_from(JOINT_TYPES)))
    return ("raw", draw(st.integers(0, len(BASE))), draw(st.sampled_from(["cut", "junk"])))


def apply(mutations: list[tuple]) -> str:
    root = ET.fromstring(BASE.split("?>", 1)[1])
    raw = None
    for m in mutations:
        if m[0] == "value":
            (owner_kind, sub, attr), owner, v = m[1], m[2], m[3]
            el = find(root, owner_kind, owner)
            target = el.find(sub) if el is not None else None
            if target is None and el is not None:
                target = ET.SubElement(el, sub.split("/")[-1]) if "/" not in sub else None
            if target is not None:
                target.set(attr, v)
        elif m[0] == "remove":
            el = find(root, "link", m[1]) or find(root, "joint", m[1])
            if el is None:
                continue
            if m[2] == "whole":
                root.remove(el)
                continue
            parent_path, _, leaf = m[2].rpartition("/")
            holder = el.find(parent_path) if parent_path else el
            child = holder.find(leaf) if holder is not None else None
            if child is not None:
                holder.remove(child)
        elif m[0] == "extension":
            add_extension(root, *m[1:])
        elif m[0] == "structure":
            what, link, joint, jtype = m[1:]
            j = find(root, "joint", joint)
            if what == "loop":
                ET.SubElement(root, "joint", name="loop", type="revolute").extend([
                    ET.Element("parent", link="tool"), ET.Element("child", link=link),
                    ET.Element("axis", xyz="1 0 0"),
                    ET.Element("limit", lower="-1", upper="1", effort="1", velocity="1")])
            elif what == "type" and j is not None:
                j.set("type", jtype)
            elif what == "mimic" and j is not None:
                ET.SubElement(j, "mimic", joint="j1", multiplier="1")
            elif what == "dup-link":
                root.append(ET.fromstring(f'<link name="{link}"/>'))
            elif what == "dup-joint" and j is not None:
                root.append(ET.fromstring(ET.tostring(j)))
            elif what == "dangling" and j is not None:
                j.find("child").set("link", "nowhere") if j.find("child") is not None else None
            elif what == "second-root":
                root.append(ET.fromstring('<link name="orphan"><inertial><mass value="1"/>'
                                          '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" '
                                          'izz="1"/></inertial></link>'))
            elif what == "self" and j is not None and j.find("child") is not None:
                j.find("child").set("link", j.find("parent").get("link"))
            elif what == "root-tag":
                root.tag = "robots"
        else:
            raw = m
    text = '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode")
    if raw is not None:
        pos = raw[1] % max(len(text), 1)
        text = text[:pos] if raw[2] == "cut" else text[:pos] + "<<&junk>" + text[pos:]
    return text


def add_extension(root: ET.Element, what: str, joint: str, v: str) -> None:
    """An extension element with the value ``v``: gravity, or a transmission's rotor inertia
    (with a sound gear ratio) or gear ratio (with a sound rotor inertia)."""
    if what == "gravity":
        ET.SubElement(root, "{urn:fixedtime-robot}gravity", xyz=v)
        return
    tr = ET.SubElement(root, "transmission", name=f"t_{joint}")
    ET.SubElement(tr, "joint", name=joint)
    act = ET.SubElement(tr, "actuator", name=f"m_{joint}")
    ET.SubElement(act, "{http://drake.mit.edu}rotor_inertia",
                  value=v if what == "rotor" else "1e-4")
    ET.SubElement(act, "{http://drake.mit.edu}gear_ratio", value=v if what == "gear" else "50")


def check_urdf_reply(reply: dict, text: str) -> None:
    assert reply["outcome"] in ("error", "model"), (reply, text)
    if reply["outcome"] == "error":
        assert reply["message"].strip() and "\n" not in reply["message"].strip(), reply
    else:
        assert reply["valid"], (reply["why"], text)
