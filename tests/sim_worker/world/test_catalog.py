"""The object-world file: malformed files fail with file, line and key; nothing half-loaded."""

from __future__ import annotations

import pytest

from sim_worker.world.catalog import WorldFileError, load_world, parse_world

GOOD = """\
classes:
  Saw:
    Cross_Saw:
      components:
        - {category: Handle, class: Saw_Handle, material: Wood, shape: box, size: [0.12, 0.035, 0.11], mass: 0.20}
        - {category: Blade, class: Saw_Blade, material: Metal, shape: box, size: [0.45, 0.0012, 0.11], mass: 0.28}
"""


def test_a_good_file_loads_with_derived_geometry():
    world = parse_world(GOOD)
    saw = world.instances["Cross_Saw"]
    assert saw.object_class == "Saw" and saw.mass_kg == pytest.approx(0.48)
    assert saw.components[1].grip_width_m == pytest.approx(0.0012)


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (("material: Wood", "material: Steel"), "line 5) material: unknown material 'Steel'"),
        (("category: Blade", "category: Tip"), "line 6) category: unknown component category 'Tip'"),
        (("size: [0.12, 0.035, 0.11]", "size: [0.12, 0.035]"), "a box needs 3 dimension(s)"),
        (("mass: 0.28", "mass: -1"), "line 6) mass: -1 is outside the plausible range"),
        (("mass: 0.28}", "mass: 0.28, colour: red}"), "colour: unknown key"),
        (("class: Saw_Blade", "class: Saw_Handle"), "Saw_Handle is a Metal Blade here but a Wood Handle"),
        (("    Cross_Saw:\n", "    Cross_Saw:\n   bad: [\n"), "line 4"),
        (("mass: 0.28}", "mass: 0.28, mount: top}"), "line 6) mount: expected side or top, on a Handle"),
        (("mass: 0.20}", "mass: 0.20, mount: under}"), "line 5) mount: expected side or top"),
    ],
)
def test_malformed_world_files_name_the_line_and_key(change, expected):
    with pytest.raises(WorldFileError) as info:
        parse_world(GOOD.replace(*change), "objects.yaml")
    assert "objects.yaml" in str(info.value) and expected in str(info.value)


def test_a_lid_must_say_how_it_opens():
    text = GOOD.replace("category: Handle, class: Saw_Handle", "category: Lid, class: Saw_Handle")
    with pytest.raises(WorldFileError, match="a Lid needs `lid: lift|hinge`"):
        parse_world(text, "objects.yaml")


def test_the_bundled_world_loads():
    world = load_world()
    assert len(world.seed_instances()) >= 170
    assert {"Cross_Saw", "Glass_Lid_Cup", "Wire_Stripper_1", "Thread_Locker_Glue_1"} <= set(world.instances)
