"""The arm as a URDF text with the peg (or a gripper) and the TCP added, for engines that load URDF.

Single-arm scene: the peg is a fixed child link of the flange with the scene's mass and the
inertia of a solid cylinder about its centre, the TCP a massless fixed link at the centre of
the peg's tip face, and the flange collides as FLANGE_CYLINDERS. Dual-arm scene: a palm link
and two prismatic finger links (the right finger declared a mimic of the left, for engines that
read mimic tags), and the TCP link at the arm's TCP offset. Mesh paths are made absolute so
the text can be loaded from anywhere.
"""

from __future__ import annotations

import re

from backends.scene import SceneDescription

FLANGE_LINK = "lbr_iiwa_link_7"
PEG_LINK = "peg"
TCP_LINK = "tcp"
PALM_LINK = "palm"
FINGER_LINKS = ("finger_left", "finger_right")
FINGER_JOINTS = ("finger_left_joint", "finger_right_joint")
# The flange's collision shape in the single-arm scene, where its face is the end stop of a full
# insertion, resting on the box top: cylinders instead of link 7's mesh, which engines collide
# slowly against boxes. (radius, z bottom, z top), m, in link 7's frame, fitted to the mesh's
# convex hull: the face, the hull's flat end (a 16-gon of radius 31.1 mm at z = 45.02 mm), the
# only part of the link that reaches the box; then the link's body above it (the hull's widest
# radius). MuJoCo and PyBullet collide these; DART keeps the hull (see its adapter).
FLANGE_CYLINDERS = ((0.0311, 0.0370, 0.04502), (0.0521, -0.0099, 0.0370))


def box_inertia(mass: float, half_size: tuple[float, float, float]) -> tuple[float, float, float]:
    """Principal moments (kg m^2) of a solid box about its centre."""
    x, y, z = (2 * h for h in half_size)
    return mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12


def peg_inertia(scene: SceneDescription) -> tuple[float, float, float]:
    """Principal moments (kg m^2) of the solid cylinder peg about its centre: (lateral, lateral, axial)."""
    peg = scene.peg
    radius = peg.diameter / 2
    lateral = peg.mass * (3 * radius**2 + peg.length**2) / 12
    return lateral, lateral, peg.mass * radius**2 / 2


def arm_urdf(scene: SceneDescription, joint_damping: float = 0.0) -> str:
    """The arm's URDF text with absolute mesh paths and the given joint damping, nothing added."""
    source = scene.robot_urdf
    text = source.read_text()
    mesh_dir = source.parent
    text = re.sub(
        r'filename="(?!/)([^"]+)"',
        lambda match: f'filename="{(mesh_dir / match.group(1)).as_posix()}"',
        text,
    )
    return re.sub(r'damping="[^"]*"', f'damping="{joint_damping:g}"', text)


def flange_collisions() -> str:
    """FLANGE_CYLINDERS as URDF <collision> elements."""
    return "".join(
        f'<collision><origin xyz="0 0 {(bottom + top) / 2!r}" rpy="0 0 0"/>'
        f'<geometry><cylinder radius="{radius!r}" length="{top - bottom!r}"/></geometry></collision>'
        for radius, bottom, top in FLANGE_CYLINDERS
    )


def urdf_with_peg(scene: SceneDescription, joint_damping: float = 0.0, flange_cylinders: bool = True) -> str:
    """The arm's URDF text with the peg and TCP links, absolute mesh paths and the given joint
    damping; the flange collides as FLANGE_CYLINDERS, or (`flange_cylinders=False`) as its mesh."""
    text = arm_urdf(scene, joint_damping)
    if flange_cylinders:
        flange = re.compile(rf'(<link name="{FLANGE_LINK}">.*?)<collision>.*?</collision>(.*?</link>)', re.DOTALL)
        text, replaced = flange.subn(lambda match: match.group(1) + flange_collisions() + match.group(2), text)
        if replaced != 1:
            raise ValueError(f"{scene.robot_urdf}: expected one <collision> of {FLANGE_LINK}")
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


def _box_link(name: str, mass: float, half_size: tuple[float, float, float]) -> str:
    ixx, iyy, izz = box_inertia(mass, half_size)
    size = " ".join(repr(2 * h) for h in half_size)
    return f"""
  <link name="{name}">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="{mass!r}"/>
      <inertia ixx="{ixx!r}" ixy="0" ixz="0" iyy="{iyy!r}" iyz="0" izz="{izz!r}"/>
    </inertial>
    <visual><geometry><box size="{size}"/></geometry></visual>
    <collision><geometry><box size="{size}"/></geometry></collision>
  </link>"""


def urdf_with_gripper(scene: SceneDescription, arm: int, joint_damping: float = 0.0) -> str:
    """The arm's URDF with the scene's parallel gripper and the TCP link of arm `arm` (0 peg arm, 1 helper).

    Finger joint positions are the distance of each inner face from the hand axis, in
    [0, max_opening / 2]; the right finger mimics the left.
    """
    gripper = scene.gripper
    if gripper is None:
        raise ValueError("this scene has no gripper")
    text = arm_urdf(scene, joint_damping)
    palm_z = gripper.mount_offset + gripper.palm_half_size[2]
    finger_z = gripper.finger_top + gripper.finger_half_size[2]
    thickness = gripper.finger_half_size[1]
    travel = gripper.max_opening / 2
    parts = [
        f"""
  <joint name="palm_mount" type="fixed">
    <parent link="{FLANGE_LINK}"/>
    <child link="{PALM_LINK}"/>
    <origin xyz="0 0 {palm_z!r}" rpy="0 0 0"/>
  </joint>""",
        _box_link(PALM_LINK, gripper.palm_mass, gripper.palm_half_size),
    ]
    for link, joint, sign in zip(FINGER_LINKS, FINGER_JOINTS, (1.0, -1.0), strict=True):
        mimic = f'\n    <mimic joint="{FINGER_JOINTS[0]}" multiplier="1" offset="0"/>' if sign < 0 else ""
        parts.append(f"""
  <joint name="{joint}" type="prismatic">
    <parent link="{FLANGE_LINK}"/>
    <child link="{link}"/>
    <origin xyz="0 {sign * thickness!r} {finger_z!r}" rpy="0 0 0"/>
    <axis xyz="0 {sign:g} 0"/>
    <limit lower="0" upper="{travel!r}" effort="{gripper.max_force!r}" velocity="0.5"/>{mimic}
  </joint>""")
        parts.append(_box_link(link, gripper.finger_mass, gripper.finger_half_size))
    parts.append(f"""
  <joint name="tcp_mount" type="fixed">
    <parent link="{FLANGE_LINK}"/>
    <child link="{TCP_LINK}"/>
    <origin xyz="0 0 {scene.tcp_offset(arm)!r}" rpy="0 0 0"/>
  </joint>
  <link name="{TCP_LINK}"/>
""")
    return text.replace("</robot>", "".join(parts) + "</robot>")


def urdf_for_arm(scene: SceneDescription, arm: int, joint_damping: float = 0.0, flange_cylinders: bool = True) -> str:
    """Arm `arm`'s URDF with what its flange carries: the welded peg (a scene without a gripper;
    `flange_cylinders` as in `urdf_with_peg`) or its gripper."""
    if scene.gripper is None:
        return urdf_with_peg(scene, joint_damping, flange_cylinders)
    return urdf_with_gripper(scene, arm, joint_damping)
