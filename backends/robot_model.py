"""The arm as a URDF text with the peg and the TCP added, for engines that load the arm from URDF.

The peg is a fixed child link of the flange with the scene's mass and the inertia of a solid
cylinder about its centre, and the TCP a massless fixed link at the centre of the peg's tip
face; mesh paths are made absolute so the text can be loaded from anywhere. Every engine then
sees the same arm, peg included, as MuJoCo builds it from the same description.
"""

from __future__ import annotations

import re

from backends.scene import SceneDescription

FLANGE_LINK = "lbr_iiwa_link_7"
PEG_LINK = "peg"
TCP_LINK = "tcp"


def peg_inertia(scene: SceneDescription) -> tuple[float, float, float]:
    """Principal moments (kg m^2) of the solid cylinder peg about its centre: (lateral, lateral, axial)."""
    peg = scene.peg
    radius = peg.diameter / 2
    lateral = peg.mass * (3 * radius**2 + peg.length**2) / 12
    return lateral, lateral, peg.mass * radius**2 / 2


def urdf_with_peg(scene: SceneDescription, joint_damping: float = 0.0) -> str:
    """The arm's URDF text with the peg and TCP links, absolute mesh paths and the given joint damping."""
    source = scene.robot_urdf
    text = source.read_text()
    mesh_dir = source.parent
    text = re.sub(
        r'filename="(?!/)([^"]+)"',
        lambda match: f'filename="{(mesh_dir / match.group(1)).as_posix()}"',
        text,
    )
    text = re.sub(r'damping="[^"]*"', f'damping="{joint_damping:g}"', text)
    peg = scene.peg
    radius = peg.diameter / 2
    ixx, iyy, izz = peg_inertia(scene)
    centre = peg.flange_offset + peg.length / 2
    links = f"""
  <joint name="peg_mount" type="fixed">
    <parent link="{FLANGE_LINK}"/>
    <child link="{PEG_LINK}"/>
    <origin xyz="0 0 {centre!r}" rpy="0 0 0"/>
  </joint>
  <link name="{PEG_LINK}">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="{peg.mass!r}"/>
      <inertia ixx="{ixx!r}" ixy="0" ixz="0" iyy="{iyy!r}" iyz="0" izz="{izz!r}"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="{radius!r}" length="{peg.length!r}"/></geometry>
    </visual>
    <collision>
      <geometry><cylinder radius="{radius!r}" length="{peg.length!r}"/></geometry>
    </collision>
  </link>
  <joint name="tcp_mount" type="fixed">
    <parent link="{PEG_LINK}"/>
    <child link="{TCP_LINK}"/>
    <origin xyz="0 0 {peg.length / 2!r}" rpy="0 0 0"/>
  </joint>
  <link name="{TCP_LINK}"/>
"""
    return text.replace("</robot>", links + "</robot>")
