# The object world: physical ground truth of the industrial objects in the simulated factory, read by the
# MuJoCo simulator and the expert labeller (sim_worker/world/catalog.py). The seed knowledge graph gets only
# the semantics (class, instance, component class, category, material); everything else stays here.
#
# Units: m, kg, N, Nm, N/m.
#   size: box [x, y, z] full extents (z vertical as it rests on the table, x the long horizontal side);
#         cylinder [diameter, length] (axis z = upright by default, axis x = lying along the table);
#         sphere [diameter].
#   mass: kg of that component, contents included (a full bottle, a packed box).
#   Handle: `mount: top` for a carrying handle across the top (default: beside the body, with a hand gap).
#   Lid: `lid: lift|hinge`, `hold_N` = pull needed to open it. Threaded Head: `thread_seat_Nm` = seating torque.
#   stiffness_N_per_m on deformable parts only; crush_N where a part breaks under a rigid jaw well below what
#   its material suggests; porous / rough where a surface defeats (or, rough: false, admits) a suction cup
#   against its material's default.
# Objects marked `in_seed: false` exist in the factory but not in the knowledge graph (paper §4.3).
classes:

  # ---------------------------------------------------------------- Hand tools
  Saw:
    Cross_Saw:
      components:
        - {category: Handle, class: Saw_Handle, material: Wood, shape: box, size: [0.12, 0.035, 0.11], mass: 0.20}
        - {category: Blade, class: Saw_Blade, material: Metal, shape: box, size: [0.45, 0.0012, 0.11], mass: 0.28}
    Forest_Saw:
      components:
        - {category: Handle, class: Saw_Handle, material: Wood, shape: box, size: [0.13, 0.038, 0.12], mass: 0.24}
        - {category: Blade, class: Saw_Blade, material: Metal, shape: box, size: [0.55, 0.0012, 0.13], mass: 0.40}
  Plier:
    Plier_1:
      components:
        - {category: Handle, class: Plier_Handle, material: Plastic, shape: box, size: [0.11, 0.05, 0.018], mass: 0.09}
        - {category: Head, class: Plier_Head, material: Metal, shape: box, size: [0.07, 0.03, 0.014], mass: 0.17}
    Plier_2:
      components:
        - {category: Handle, class: Plier_Handle, material: Plastic, shape: box, size: [0.12, 0.05, 0.016], mass: 0.08}
        - {category: Head, class: Plier_Head, material: Metal, shape: box, size: [0.08, 0.018, 0.01], mass: 0.09}
  Screwdriver:
    Flathead_Screwdriver:
      components:
        - {category: Handle, class: Screwdriver_Handle_Wood, material: Wood, shape: cylinder, axis: x, size: [0.032, 0.11], mass: 0.06}
        - {category: Head, class: Screwdriver_Head, material: Metal, shape: cylinder, axis: x, size: [0.006, 0.15], mass: 0.03}
    Flexible_Screwdriver:
      components:
        - {category: Handle, class: Screwdriver_Handle, material: Plastic, shape: cylinder, axis: x, size: [0.03, 0.10], mass: 0.04}
        - {category: Head, class: Screwdriver_Head, material: Metal, shape: cylinder, axis: x, size: [0.008, 0.25], mass: 0.06}
  Hammer:
    Claw_Hammer:
      components:
        - {category: Handle, class: Hammer_Handle, material: Wood, shape: box, size: [0.30, 0.032, 0.025], mass: 0.15}
        - {category: Head, class: Hammer_Head, material: Metal, shape: box, size: [0.12, 0.026, 0.026], mass: 0.45}
    Club_Hammer:
      components:
        - {category: Handle, class: Hammer_Handle, material: Wood, shape: box, size: [0.26, 0.035, 0.03], mass: 0.17}
        - {category: Head, class: Hammer_Head, material: Metal, shape: box, size: [0.11, 0.045, 0.045], mass: 1.00}
  Wrench:
    Adjustable_Wrench:
      components:
        - {category: Handle, class: Wrench_Handle, material: Metal, shape: box, size: [0.15, 0.022, 0.01], mass: 0.18}
        - {category: Head, class: Wrench_Head, material: Metal, shape: box, size: [0.06, 0.055, 0.014], mass: 0.17}
    Pipe_Wrench:
      components:
        - {category: Handle, class: Wrench_Handle, material: Metal, shape: box, size: [0.26, 0.035, 0.02], mass: 0.65}
        - {category: Head, class: Wrench_Head, material: Metal, shape: box, size: [0.10, 0.07, 0.03], mass: 0.65, rough: true}
  File:
    Flat_File:
      components:
        - {category: Handle, class: File_Handle, material: Wood, shape: cylinder, axis: x, size: [0.03, 0.10], mass: 0.04}
        - {category: Blade, class: File_Blade, material: Metal, shape: box, size: [0.20, 0.02, 0.005], mass: 0.14, rough: true}
  Chisel:
    Wood_Chisel:
      components:
        - {category: Handle, class: Chisel_Handle, material: Wood, shape: cylinder, axis: x, size: [0.035, 0.12], mass: 0.07}
        - {category: Blade, class: Chisel_Blade, material: Metal, shape: box, size: [0.13, 0.02, 0.006], mass: 0.11}
  Box_Cutter:
    Box_Cutter_1:
      components:
        - {category: Handle, class: Box_Cutter_Handle, material: Plastic, shape: box, size: [0.14, 0.025, 0.018], mass: 0.035}
        - {category: Blade, class: Box_Cutter_Blade, material: Metal, shape: box, size: [0.04, 0.018, 0.0005], mass: 0.0025}
  Utility_Knife:
    Utility_Knife_1:
      components:
        - {category: Handle, class: Utility_Knife_Handle, material: Metal, shape: box, size: [0.155, 0.028, 0.02], mass: 0.17}
        - {category: Blade, class: Box_Cutter_Blade, material: Metal, shape: box, size: [0.03, 0.019, 0.0006], mass: 0.0025}
  Scissor:
    Scissor_1:
      components:
        - {category: Handle, class: Scissor_Handle, material: Plastic, shape: box, size: [0.09, 0.07, 0.012], mass: 0.04}
        - {category: Blade, class: Scissor_Blade, material: Metal, shape: box, size: [0.12, 0.025, 0.004], mass: 0.06}
  Tape_Measure:
    Tape_Measure_3m:
      components:
        - {category: Body, class: Tape_Measure_Body, material: Plastic, shape: box, size: [0.07, 0.035, 0.065], mass: 0.15}
    Tape_Measure_8m:
      components:
        - {category: Body, class: Tape_Measure_Body, material: Plastic, shape: box, size: [0.085, 0.045, 0.085], mass: 0.35}
  Spirit_Level:
    Spirit_Level_Short:
      components:
        - {category: Body, class: Spirit_Level_Body, material: Metal, shape: box, size: [0.25, 0.025, 0.05], mass: 0.22}
    Spirit_Level_Long:
      components:
        - {category: Body, class: Spirit_Level_Body, material: Metal, shape: box, size: [0.60, 0.028, 0.055], mass: 0.60}
  Clamp:
    C_Clamp_Small:
      components:
        - {category: Body, class: C_Clamp_Body, material: Metal, shape: box, size: [0.15, 0.018, 0.10], mass: 0.45, rough: true}
    C_Clamp_Large:
      components:
        - {category: Body, class: C_Clamp_Body, material: Metal, shape: box, size: [0.24, 0.028, 0.16], mass: 1.30, rough: true}
  Allen_Key:
    Allen_Key_T_Handle:
      components:
        - {category: Handle, class: Allen_Key_Handle, material: Plastic, shape: box, size: [0.10, 0.025, 0.025], mass: 0.04}
        - {category: Body, class: Allen_Key_Body, material: Metal, shape: cylinder, axis: x, size: [0.005, 0.15], mass: 0.02}
  Mallet:
    Rubber_Mallet:
      components:
        - {category: Handle, class: Hammer_Handle, material: Wood, shape: box, size: [0.25, 0.03, 0.025], mass: 0.12}
        - {category: Head, class: Mallet_Head_Rubber, material: Rubber, shape: cylinder, axis: x, size: [0.06, 0.11], mass: 0.35}

  # ---------------------------------------------------------------- Power tools
  Drill:
    Cordless_Drill:
      components:
        - {category: Body, class: Drill_Body, material: Plastic, shape: box, size: [0.20, 0.08, 0.22], mass: 1.20}
        - {category: Head, class: Drill_Head, material: Metal, shape: cylinder, axis: x, size: [0.04, 0.08], mass: 0.25}
  Angle_Grinder:
    Angle_Grinder_1:
      components:
        - {category: Body, class: Grinder_Body, material: Plastic, shape: cylinder, axis: x, size: [0.075, 0.28], mass: 1.20}
        - {category: Head, class: Grinder_Head, material: Metal, shape: box, size: [0.12, 0.12, 0.07], mass: 0.55}
  Glue_Gun:
    Glue_Gun_1:
      components:
        - {category: Body, class: Glue_Gun_Body, material: Plastic, shape: box, size: [0.18, 0.04, 0.16], mass: 0.25}
  Soldering_Iron:
    Soldering_Iron_1:
      components:
        - {category: Handle, class: Soldering_Iron_Handle, material: Plastic, shape: cylinder, axis: x, size: [0.025, 0.12], mass: 0.05}
        - {category: Head, class: Soldering_Iron_Head, material: Metal, shape: cylinder, axis: x, size: [0.006, 0.08], mass: 0.015}

  # ---------------------------------------------------------------- Fasteners (threaded heads: Screw task)
  Machine_Screw:  # "Screw" is the task category; an entity name means one thing
    M3_Screw:
      components:
        - {category: Body, class: Threaded_Shank, material: Metal, shape: cylinder, size: [0.003, 0.012], mass: 0.0006}
        - {category: Head, class: Screw_Head, material: Metal, shape: cylinder, size: [0.0055, 0.003], mass: 0.0005, thread_seat_Nm: 2.0}
    M4_Screw:
      components:
        - {category: Body, class: Threaded_Shank, material: Metal, shape: cylinder, size: [0.004, 0.016], mass: 0.0015}
        - {category: Head, class: Screw_Head, material: Metal, shape: cylinder, size: [0.007, 0.0035], mass: 0.0007, thread_seat_Nm: 2.5}
    M5_Screw:
      components:
        - {category: Body, class: Threaded_Shank, material: Metal, shape: cylinder, size: [0.005, 0.02], mass: 0.0028}
        - {category: Head, class: Screw_Head, material: Metal, shape: cylinder, size: [0.0085, 0.004], mass: 0.0012, thread_seat_Nm: 3.5}
    M6_Screw:
      components:
        - {category: Body, class: Threaded_Shank, material: Metal, shape: cylinder, size: [0.006, 0.025], mass: 0.005}
        - {category: Head, class: Screw_Head, material: Metal, shape: cylinder, size: [0.010, 0.005], mass: 0.0025, thread_seat_Nm: 5.0}
    M8_Screw:
      in_seed: false
      components:
        - {category: Body, class: Threaded_Shank, material: Metal, shape: cylinder, size: [0.008, 0.03], mass: 0.011}
        - {category: Head, class: Screw_Head, material: Metal, shape: cylinder, size: [0.013, 0.008], mass: 0.006, thread_seat_Nm: 6.0}
  Bolt:
    M6_Bolt:
      components:
        - {category: Body, class: Threaded_Shank, material: Metal, shape: cylinder, size: [0.006, 0.04], mass: 0.0085}
        - {category: Head, class: Hex_Head, material: Metal, shape: cylinder, size: [0.0115, 0.004], mass: 0.003, thread_seat_Nm: 5.5}
    M8_Bolt:
      components:
        - {category: Body, class: Threaded_Shank, material: Metal, shape: cylinder, size: [0.008, 0.05], mass: 0.019}
        - {category: Head, class: Hex_Head, material: Metal, shape: cylinder, size: [0.0147, 0.0053], mass: 0.006, thread_seat_Nm: 6.5}
    M10_Bolt:
      components:
        - {category: Body, class: Threaded_Shank, material: Metal, shape: cylinder, size: [0.010, 0.06], mass: 0.035}
        - {category: Head, class: Hex_Head, material: Metal, shape: cylinder, size: [0.018, 0.0064], mass: 0.011, thread_seat_Nm: 7.5}
  Wood_Screw:
    Wood_Screw_4x40:
      components:
        - {category: Body, class: Wood_Screw_Shank, material: Metal, shape: cylinder, size: [0.004, 0.037], mass: 0.003}
        - {category: Head, class: Screw_Head, material: Metal, shape: cylinder, size: [0.008, 0.003], mass: 0.0007, thread_seat_Nm: 3.0}
    Wood_Screw_5x60:
      components:
        - {category: Body, class: Wood_Screw_Shank, material: Metal, shape: cylinder, size: [0.005, 0.056], mass: 0.006}
        - {category: Head, class: Screw_Head, material: Metal, shape: cylinder, size: [0.0095, 0.004], mass: 0.0012, thread_seat_Nm: 4.0}
  Lag_Screw:
    Lag_Screw_6x50:
      components:
        - {category: Body, class: Wood_Screw_Shank, material: Metal, shape: cylinder, size: [0.006, 0.046], mass: 0.009}
        - {category: Head, class: Hex_Head, material: Metal, shape: cylinder, size: [0.0115, 0.004], mass: 0.003, thread_seat_Nm: 5.5}
    Lag_Screw_8x80:
      components:
        - {category: Body, class: Wood_Screw_Shank, material: Metal, shape: cylinder, size: [0.008, 0.075], mass: 0.026}
        - {category: Head, class: Hex_Head, material: Metal, shape: cylinder, size: [0.0147, 0.0053], mass: 0.006, thread_seat_Nm: 7.0}
    Lag_Screw_10x100:
      components:
        - {category: Body, class: Wood_Screw_Shank, material: Metal, shape: cylinder, size: [0.010, 0.094], mass: 0.05}
        - {category: Head, class: Hex_Head, material: Metal, shape: cylinder, size: [0.018, 0.0064], mass: 0.011, thread_seat_Nm: 7.5}
  Nut:
    M6_Nut:
      components:
        - {category: Body, class: Nut_Body, material: Metal, shape: cylinder, size: [0.0115, 0.005], mass: 0.0025}
    M10_Nut:
      components:
        - {category: Body, class: Nut_Body, material: Metal, shape: cylinder, size: [0.019, 0.008], mass: 0.011}
  Washer:
    M8_Washer:
      components:
        - {category: Body, class: Washer_Body, material: Metal, shape: cylinder, size: [0.016, 0.0016], mass: 0.0018}
    M12_Washer:
      components:
        - {category: Body, class: Washer_Body, material: Metal, shape: cylinder, size: [0.024, 0.0025], mass: 0.0055}
  Rivet:
    Pop_Rivet_4mm:
      components:
        - {category: Body, class: Rivet_Body, material: Metal, shape: cylinder, size: [0.004, 0.028], mass: 0.0015}

  # ---------------------------------------------------------------- Electronic parts
  PCB:
    PCB_Bare:
      components:
        - {category: Body, class: PCB_Board, material: Plastic, shape: box, size: [0.10, 0.08, 0.0016], mass: 0.014, crush_N: 25}
    PCB_Populated:
      components:
        - {category: Body, class: PCB_Board, material: Plastic, shape: box, size: [0.16, 0.10, 0.02], mass: 0.09, crush_N: 20}
  Relay:
    Relay_12V:
      components:
        - {category: Body, class: Relay_Body, material: Plastic, shape: box, size: [0.028, 0.021, 0.035], mass: 0.02}
  Capacitor:
    Electrolytic_Capacitor:
      components:
        - {category: Body, class: Capacitor_Body, material: Metal, shape: cylinder, size: [0.035, 0.05], mass: 0.06}
  Microcontroller_Board:
    Arduino_Uno_1:
      components:
        - {category: Body, class: PCB_Board, material: Plastic, shape: box, size: [0.069, 0.053, 0.015], mass: 0.025, crush_N: 30}
  Connector:
    Terminal_Block:
      components:
        - {category: Body, class: Connector_Body, material: Plastic, shape: box, size: [0.10, 0.02, 0.018], mass: 0.03}
  Sensor_Module:
    Ultrasonic_Sensor:
      components:
        - {category: Body, class: PCB_Board, material: Plastic, shape: box, size: [0.045, 0.02, 0.015], mass: 0.009, crush_N: 15}
  Battery:
    AA_Battery:
      components:
        - {category: Body, class: Battery_Cell_Body, material: Metal, shape: cylinder, axis: x, size: [0.0145, 0.0505], mass: 0.023}
    Battery_Pack_18V:
      components:
        - {category: Body, class: Battery_Pack_Body, material: Plastic, shape: box, size: [0.115, 0.078, 0.07], mass: 0.62}
  Light_Bulb:
    Incandescent_Bulb:
      components:
        - {category: Body, class: Bulb_Globe, material: Glass, shape: sphere, size: [0.06], mass: 0.02, crush_N: 10}
        - {category: Head, class: Bulb_Base, material: Metal, shape: cylinder, axis: x, size: [0.027, 0.025], mass: 0.01}

  # ---------------------------------------------------------------- Motors and drive parts
  Stepper_Motor:
    Stepper_Motor_NEMA17:
      components:
        - {category: Body, class: Stepper_Motor_Body, material: Metal, shape: box, size: [0.042, 0.042, 0.048], mass: 0.34}
    Stepper_Motor_NEMA23_56:
      components:
        - {category: Body, class: Stepper_Motor_Body, material: Metal, shape: box, size: [0.057, 0.057, 0.056], mass: 0.995}
        - {category: Head, class: Motor_Shaft, material: Metal, shape: cylinder, axis: x, size: [0.00635, 0.021], mass: 0.005}
    Stepper_Motor_NEMA23_76:
      components:
        - {category: Body, class: Stepper_Motor_Body, material: Metal, shape: box, size: [0.057, 0.057, 0.076], mass: 1.35}
        - {category: Head, class: Motor_Shaft, material: Metal, shape: cylinder, axis: x, size: [0.008, 0.021], mass: 0.008}
    Stepper_Motor_NEMA34:
      in_seed: false
      components:
        - {category: Body, class: Stepper_Motor_Body, material: Metal, shape: box, size: [0.086, 0.086, 0.066], mass: 1.95}
        - {category: Head, class: Motor_Shaft, material: Metal, shape: cylinder, axis: x, size: [0.014, 0.03], mass: 0.035}
  DC_Motor:
    DC_Motor_Small:
      components:
        - {category: Body, class: DC_Motor_Body, material: Metal, shape: cylinder, size: [0.036, 0.057], mass: 0.20}
    DC_Motor_Geared:
      components:
        - {category: Body, class: DC_Motor_Body, material: Metal, shape: cylinder, axis: x, size: [0.06, 0.16], mass: 0.88}
        - {category: Head, class: Motor_Shaft, material: Metal, shape: cylinder, axis: x, size: [0.012, 0.03], mass: 0.025}
  Gear:
    Spur_Gear_Steel:
      components:
        - {category: Body, class: Gear_Body, material: Metal, shape: cylinder, size: [0.06, 0.015], mass: 0.30}
    Gear_Block_Cast:
      components:
        - {category: Body, class: Gear_Block_Body, material: Metal, shape: box, size: [0.12, 0.08, 0.08], mass: 1.30, rough: true}

  # ---------------------------------------------------------------- Containers
  Toolbox:
    Metal_Toolbox:
      components:
        - {category: Body, class: Toolbox_Body_Metal, material: Metal, shape: box, size: [0.40, 0.20, 0.14], mass: 1.00}
        - {category: Lid, class: Toolbox_Lid_Metal, material: Metal, shape: box, size: [0.40, 0.20, 0.03], mass: 0.33, lid: hinge, hold_N: 6.0}
        - {category: Handle, class: Toolbox_Handle, material: Plastic, shape: box, size: [0.12, 0.022, 0.03], mass: 0.07, mount: top}
  Storage_Bin:
    Storage_Bin_Small:
      components:
        - {category: Body, class: Bin_Body, material: Plastic, shape: box, size: [0.16, 0.10, 0.075], mass: 0.08}
    Storage_Bin_Large:
      components:
        - {category: Body, class: Bin_Body, material: Plastic, shape: box, size: [0.40, 0.30, 0.22], mass: 1.00}
        - {category: Lid, class: Container_Lid, material: Plastic, shape: box, size: [0.40, 0.30, 0.015], mass: 0.35, lid: lift, hold_N: 6.0}
  Jar:
    Glass_Jar:
      pourable: true
      components:
        - {category: Body, class: Jar_Body_Glass, material: Glass, shape: cylinder, size: [0.085, 0.12], mass: 0.55}
        - {category: Lid, class: Jar_Lid, material: Metal, shape: cylinder, size: [0.07, 0.012], mass: 0.02, lid: lift, hold_N: 8.0}
    Plastic_Jar:
      pourable: true
      components:
        - {category: Body, class: Jar_Body_Plastic, material: Plastic, shape: cylinder, size: [0.10, 0.13], mass: 0.45}
        - {category: Lid, class: Jar_Lid, material: Metal, shape: cylinder, size: [0.085, 0.014], mass: 0.025, lid: lift, hold_N: 6.0}
  Container:
    Container_1:
      components:
        - {category: Body, class: Container_Body, material: Plastic, shape: box, size: [0.18, 0.12, 0.07], mass: 0.08}
        - {category: Lid, class: Container_Lid, material: Plastic, shape: box, size: [0.185, 0.125, 0.012], mass: 0.03, lid: lift, hold_N: 4.0}
    Container_2:
      components:
        - {category: Body, class: Tin_Body, material: Metal, shape: cylinder, size: [0.10, 0.10], mass: 0.12}
        - {category: Lid, class: Tin_Lid, material: Metal, shape: cylinder, size: [0.102, 0.015], mass: 0.03, lid: lift, hold_N: 7.0}
  Cup:
    Glass_Lid_Cup:
      pourable: true
      components:
        - {category: Body, class: Cup_Body_Metal, material: Metal, shape: cylinder, size: [0.08, 0.10], mass: 0.25}
        - {category: Lid, class: Cup_Lid_Glass, material: Glass, shape: cylinder, size: [0.085, 0.012], mass: 0.09, lid: lift, hold_N: 3.0}
    Paper_Cup:
      pourable: true
      components:
        - {category: Body, class: Cup_Body_Paper, material: Paper, shape: cylinder, size: [0.08, 0.095], mass: 0.01, crush_N: 8}
    Plastic_Cup:
      pourable: true
      components:
        - {category: Body, class: Cup_Body_Plastic, material: Plastic, shape: cylinder, size: [0.075, 0.095], mass: 0.004, crush_N: 6}
  Tray:
    Tray_Small:
      components:
        - {category: Body, class: Tray_Body, material: Plastic, shape: box, size: [0.30, 0.20, 0.03], mass: 0.15}
    Tray_Large:
      components:
        - {category: Body, class: Tray_Body, material: Plastic, shape: box, size: [0.60, 0.40, 0.05], mass: 0.60}
  Parts_Organizer:
    Parts_Organizer_1:
      components:
        - {category: Body, class: Organizer_Body, material: Plastic, shape: box, size: [0.28, 0.19, 0.04], mass: 0.30}
        - {category: Lid, class: Organizer_Lid, material: Plastic, shape: box, size: [0.28, 0.19, 0.01], mass: 0.12, lid: hinge, hold_N: 3.0}
    Bit_Case_1:
      components:
        - {category: Body, class: Organizer_Body, material: Plastic, shape: box, size: [0.13, 0.07, 0.025], mass: 0.22}
        - {category: Lid, class: Organizer_Lid, material: Plastic, shape: box, size: [0.13, 0.07, 0.006], mass: 0.02, lid: hinge, hold_N: 2.0}

  # ---------------------------------------------------------------- Glassware and lab items
  Beaker:
    Glass_Beaker_250ml:
      pourable: true
      components:
        - {category: Body, class: Beaker_Body_Glass, material: Glass, shape: cylinder, size: [0.07, 0.095], mass: 0.10}
    Glass_Beaker_1L:
      pourable: true
      components:
        - {category: Body, class: Beaker_Body_Glass, material: Glass, shape: cylinder, size: [0.105, 0.145], mass: 0.30}
  Flask:
    Erlenmeyer_Flask:
      pourable: true
      components:
        - {category: Body, class: Flask_Body, material: Glass, shape: cylinder, size: [0.085, 0.14], mass: 0.13}
    Stoppered_Flask:
      pourable: true
      components:
        - {category: Body, class: Flask_Body, material: Glass, shape: cylinder, size: [0.105, 0.175], mass: 0.22}
        - {category: Lid, class: Flask_Stopper, material: Rubber, shape: cylinder, size: [0.035, 0.03], mass: 0.02, lid: lift, hold_N: 5.0}
  Bottle:
    Water_Bottle:
      pourable: true
      components:
        - {category: Body, class: Bottle_Body_Plastic, material: Plastic, shape: cylinder, size: [0.065, 0.20], mass: 0.52}
        - {category: Lid, class: Bottle_Cap, material: Plastic, shape: cylinder, size: [0.03, 0.015], mass: 0.002, lid: lift, hold_N: 3.0}
    Oil_Bottle_1L:
      pourable: true
      components:
        - {category: Body, class: Bottle_Body_Plastic, material: Plastic, shape: cylinder, size: [0.085, 0.26], mass: 0.93}
        - {category: Lid, class: Bottle_Cap, material: Plastic, shape: cylinder, size: [0.035, 0.02], mass: 0.004, lid: lift, hold_N: 4.0}
    Glass_Bottle:
      pourable: true
      components:
        - {category: Body, class: Bottle_Body_Glass, material: Glass, shape: cylinder, size: [0.07, 0.24], mass: 0.85}
        - {category: Lid, class: Bottle_Cap, material: Plastic, shape: cylinder, size: [0.03, 0.015], mass: 0.003, lid: lift, hold_N: 4.0}
    Squeeze_Bottle_1:
      pourable: true
      components:
        - {category: Body, class: Squeeze_Bottle_Body, material: Plastic, shape: cylinder, size: [0.075, 0.17], mass: 0.45, stiffness_N_per_m: 2000}
        - {category: Lid, class: Bottle_Cap, material: Plastic, shape: cylinder, size: [0.03, 0.03], mass: 0.006, lid: lift, hold_N: 3.0}
    Coolant_Bottle_2L:
      in_seed: false
      pourable: true
      components:
        - {category: Body, class: Bottle_Body_Plastic, material: Plastic, shape: cylinder, size: [0.11, 0.30], mass: 2.05}
        - {category: Lid, class: Bottle_Cap, material: Plastic, shape: cylinder, size: [0.04, 0.025], mass: 0.008, lid: lift, hold_N: 4.0}

  # ---------------------------------------------------------------- Kitchen-style vessels (canteen, paint shop)
  Jug:
    Plastic_Jug:
      pourable: true
      components:
        - {category: Body, class: Jug_Body_Plastic, material: Plastic, shape: cylinder, size: [0.13, 0.22], mass: 1.10}
        - {category: Handle, class: Jug_Handle, material: Plastic, shape: box, size: [0.03, 0.02, 0.12], mass: 0.05}
  Kettle:
    Electric_Kettle:
      pourable: true
      components:
        - {category: Body, class: Kettle_Body, material: Metal, shape: cylinder, size: [0.16, 0.20], mass: 0.90}
        - {category: Lid, class: Kettle_Lid, material: Plastic, shape: cylinder, size: [0.09, 0.02], mass: 0.04, lid: hinge, hold_N: 5.0}
        - {category: Handle, class: Jug_Handle, material: Plastic, shape: box, size: [0.04, 0.03, 0.18], mass: 0.10}
  Oil_Can:
    Oil_Can_1:
      pourable: true
      components:
        - {category: Body, class: Oil_Can_Body, material: Metal, shape: cylinder, size: [0.09, 0.12], mass: 0.45}
        - {category: Lid, class: Bottle_Cap, material: Plastic, shape: cylinder, size: [0.02, 0.02], mass: 0.003, lid: lift, hold_N: 2.0}
  Can:
    Paint_Can:
      pourable: true
      components:
        - {category: Body, class: Tin_Body, material: Metal, shape: cylinder, size: [0.108, 0.118], mass: 1.25}
        - {category: Lid, class: Tin_Lid, material: Metal, shape: cylinder, size: [0.10, 0.006], mass: 0.02, lid: lift, hold_N: 15.0}
    Soda_Can:
      pourable: true
      components:
        - {category: Body, class: Soda_Can_Body, material: Metal, shape: cylinder, size: [0.066, 0.122], mass: 0.37, crush_N: 35}
  Mug:
    Ceramic_Mug:
      pourable: true
      components:
        - {category: Body, class: Mug_Body, material: Ceramic, shape: cylinder, size: [0.082, 0.095], mass: 0.30}
        - {category: Handle, class: Mug_Handle, material: Ceramic, shape: box, size: [0.025, 0.015, 0.07], mass: 0.03}
    Ceramic_Mug_Large:
      pourable: true
      components:
        - {category: Body, class: Mug_Body, material: Ceramic, shape: cylinder, size: [0.095, 0.11], mass: 0.42}
        - {category: Handle, class: Mug_Handle, material: Ceramic, shape: box, size: [0.03, 0.016, 0.08], mass: 0.04}
  Pan:
    Cast_Iron_Pan:
      components:
        - {category: Body, class: Pan_Body, material: Metal, shape: cylinder, size: [0.20, 0.045], mass: 1.15, rough: true}
        - {category: Handle, class: Pan_Handle, material: Metal, shape: box, size: [0.14, 0.035, 0.022], mass: 0.20}

  # ---------------------------------------------------------------- Ceramics
  Ceramic_Insulator:
    Post_Insulator:
      components:
        - {category: Body, class: Insulator_Body, material: Ceramic, shape: cylinder, size: [0.04, 0.06], mass: 0.12}
    Pin_Insulator:
      components:
        - {category: Body, class: Insulator_Body, material: Ceramic, shape: cylinder, size: [0.11, 0.10], mass: 1.10}
  Tile:
    Ceramic_Tile_Small:
      components:
        - {category: Body, class: Tile_Body, material: Ceramic, shape: box, size: [0.10, 0.10, 0.007], mass: 0.15}
    Ceramic_Tile_Large:
      components:
        - {category: Body, class: Tile_Body, material: Ceramic, shape: box, size: [0.30, 0.30, 0.009], mass: 1.60}

  # ---------------------------------------------------------------- Paper goods
  Cardboard_Box:
    Cardboard_Box_Small:
      components:
        - {category: Body, class: Carton_Body, material: Paper, shape: box, size: [0.20, 0.15, 0.10], mass: 0.12}
    Cardboard_Box_Medium:
      components:
        - {category: Body, class: Carton_Body, material: Paper, shape: box, size: [0.30, 0.22, 0.15], mass: 1.20}
        - {category: Lid, class: Carton_Lid, material: Paper, shape: box, size: [0.30, 0.22, 0.005], mass: 0.03, lid: hinge, hold_N: 1.5}
    Cardboard_Box_Large:
      components:
        - {category: Body, class: Carton_Body, material: Paper, shape: box, size: [0.40, 0.30, 0.25], mass: 0.55}
        - {category: Lid, class: Carton_Lid, material: Paper, shape: box, size: [0.40, 0.30, 0.005], mass: 0.05, lid: hinge, hold_N: 2.0}
  Paper_Roll:
    Paper_Towel_Roll:
      components:
        - {category: Body, class: Paper_Roll_Body, material: Paper, shape: cylinder, size: [0.11, 0.23], mass: 0.15}
    Kraft_Paper_Roll:
      components:
        - {category: Body, class: Paper_Roll_Body, material: Paper, shape: cylinder, axis: x, size: [0.10, 0.50], mass: 2.00}
  Notebook:
    Notebook_A5:
      components:
        - {category: Body, class: Notebook_Body, material: Paper, shape: box, size: [0.21, 0.148, 0.012], mass: 0.20}
    Notebook_A4:
      components:
        - {category: Body, class: Notebook_Body, material: Paper, shape: box, size: [0.297, 0.21, 0.015], mass: 0.45}
  Envelope:
    Envelope_C4:
      components:
        - {category: Body, class: Envelope_Body, material: Paper, shape: box, size: [0.324, 0.229, 0.003], mass: 0.05}
        - {category: Lid, class: Envelope_Lid, material: Paper, shape: box, size: [0.324, 0.06, 0.0005], mass: 0.003, lid: hinge, hold_N: 1.0}
  Paper_Ream:
    A4_Paper_Ream:
      components:
        - {category: Body, class: Paper_Ream_Body, material: Paper, shape: box, size: [0.297, 0.21, 0.05], mass: 2.50}

  # ---------------------------------------------------------------- Packaged food (canteen, break area)
  Bread:
    Bread_Loaf:
      components:
        - {category: Body, class: Bread_Body, material: Food, shape: box, size: [0.25, 0.12, 0.11], mass: 0.50, crush_N: 6}
    Baguette:
      components:
        - {category: Body, class: Bread_Body, material: Food, shape: cylinder, axis: x, size: [0.06, 0.60], mass: 0.25, crush_N: 6}
  Fruit:
    Apple:
      components:
        - {category: Body, class: Apple_Body, material: Food, shape: sphere, size: [0.08], mass: 0.20}
    Banana:
      components:
        - {category: Body, class: Banana_Body, material: Food, shape: cylinder, axis: x, size: [0.035, 0.19], mass: 0.15, crush_N: 8}
  Sandwich_Box:
    Sandwich_Box_1:
      components:
        - {category: Body, class: Container_Body, material: Plastic, shape: box, size: [0.17, 0.17, 0.06], mass: 0.30}
        - {category: Lid, class: Container_Lid, material: Plastic, shape: box, size: [0.175, 0.175, 0.015], mass: 0.04, lid: lift, hold_N: 5.0}
  Egg:
    Egg_1:
      components:
        - {category: Body, class: Egg_Body, material: Food, shape: sphere, size: [0.05], mass: 0.057, crush_N: 10}
    Egg_Carton_6:
      components:
        - {category: Body, class: Carton_Body, material: Paper, shape: box, size: [0.155, 0.105, 0.07], mass: 0.40}
        - {category: Lid, class: Carton_Lid, material: Paper, shape: box, size: [0.155, 0.105, 0.01], mass: 0.02, lid: hinge, hold_N: 1.5}
  Snack:
    Chocolate_Bar_1:
      components:
        - {category: Body, class: Chocolate_Bar_Body, material: Food, shape: box, size: [0.155, 0.075, 0.012], mass: 0.10}
    Chips_Bag_1:
      components:
        - {category: Body, class: Chips_Bag_Body, material: Plastic, shape: box, size: [0.20, 0.12, 0.05], mass: 0.15, crush_N: 8}
    Biscuit_Pack_1:
      components:
        - {category: Body, class: Biscuit_Pack_Body, material: Paper, shape: box, size: [0.20, 0.06, 0.05], mass: 0.20, crush_N: 10}
    Biscuit_Tin_1:
      components:
        - {category: Body, class: Tin_Body, material: Metal, shape: cylinder, size: [0.21, 0.08], mass: 0.65}
        - {category: Lid, class: Tin_Lid, material: Metal, shape: cylinder, size: [0.215, 0.02], mass: 0.08, lid: lift, hold_N: 6.0}

  # ---------------------------------------------------------------- PPE
  Helmet:
    Safety_Helmet:
      components:
        - {category: Body, class: Helmet_Body, material: Plastic, shape: box, size: [0.28, 0.22, 0.15], mass: 0.37}
  Safety_Goggles:
    Safety_Goggles_1:
      components:
        - {category: Body, class: Goggles_Body, material: Plastic, shape: box, size: [0.17, 0.07, 0.06], mass: 0.08}
  Glove:
    Rubber_Glove:
      components:
        - {category: Body, class: Glove_Body_Rubber, material: Rubber, shape: box, size: [0.25, 0.11, 0.015], mass: 0.06, stiffness_N_per_m: 400}
    Leather_Work_Glove:
      components:
        - {category: Body, class: Glove_Body_Leather, material: Leather, shape: box, size: [0.26, 0.12, 0.025], mass: 0.12, stiffness_N_per_m: 800}
    Cotton_Glove:
      components:
        - {category: Body, class: Glove_Body_Fabric, material: Fabric, shape: box, size: [0.24, 0.11, 0.012], mass: 0.035, stiffness_N_per_m: 350}
  Ear_Muffs:
    Ear_Muffs_1:
      components:
        - {category: Body, class: Ear_Muffs_Body, material: Plastic, shape: box, size: [0.17, 0.08, 0.19], mass: 0.25}
  Face_Mask:
    Dust_Mask_FFP2:
      components:
        - {category: Body, class: Dust_Mask_Body, material: Fabric, shape: box, size: [0.16, 0.10, 0.05], mass: 0.012}

  # ---------------------------------------------------------------- Cables, pipes and hoses
  Cable_Reel:
    Cable_Reel_Small:
      components:
        - {category: Body, class: Cable_Reel_Body, material: Plastic, shape: cylinder, size: [0.18, 0.10], mass: 1.00}
    Cable_Reel_Large:
      components:
        - {category: Body, class: Cable_Reel_Body, material: Plastic, shape: cylinder, size: [0.26, 0.16], mass: 1.90}
  Pipe:
    PVC_Pipe:
      components:
        - {category: Body, class: Pipe_Body_Plastic, material: Plastic, shape: cylinder, axis: x, size: [0.032, 0.50], mass: 0.20}
    Copper_Pipe:
      components:
        - {category: Body, class: Pipe_Body_Metal, material: Metal, shape: cylinder, axis: x, size: [0.015, 0.50], mass: 0.14}
    Steel_Pipe:
      components:
        - {category: Body, class: Pipe_Body_Metal, material: Metal, shape: cylinder, axis: x, size: [0.0337, 0.40], mass: 1.00}
  Hose:
    Air_Hose_Coil:
      components:
        - {category: Body, class: Hose_Body, material: Rubber, shape: cylinder, size: [0.25, 0.06], mass: 0.90}

  # ---------------------------------------------------------------- Sheets and plates
  Steel_Sheet:
    Steel_Sheet_1:
      components:
        - {category: Body, class: Steel_Sheet_Body, material: Metal, shape: box, size: [0.30, 0.20, 0.001], mass: 0.47}
    Perforated_Steel_Sheet:
      components:
        - {category: Body, class: Perforated_Steel_Sheet_Body, material: Metal, shape: box, size: [0.25, 0.12, 0.0015], mass: 0.22, porous: true}
  Aluminium_Sheet:
    Aluminium_Sheet_Small:
      components:
        - {category: Body, class: Aluminium_Sheet_Body, material: Metal, shape: box, size: [0.20, 0.15, 0.002], mass: 0.16}
    Aluminium_Sheet_Large:
      components:
        - {category: Body, class: Aluminium_Sheet_Body, material: Metal, shape: box, size: [0.50, 0.30, 0.002], mass: 0.81}
  Glass_Sheet:
    Glass_Sheet_Small:
      components:
        - {category: Body, class: Glass_Sheet_Body, material: Glass, shape: box, size: [0.20, 0.15, 0.004], mass: 0.30}
    Glass_Sheet_Large:
      components:
        - {category: Body, class: Glass_Sheet_Body, material: Glass, shape: box, size: [0.40, 0.30, 0.004], mass: 1.20}
  Acrylic_Sheet:
    Acrylic_Sheet_1:
      components:
        - {category: Body, class: Acrylic_Sheet_Body, material: Plastic, shape: box, size: [0.30, 0.20, 0.003], mass: 0.20}

  # ---------------------------------------------------------------- Stone
  Brick:
    Engineering_Brick:
      components:
        - {category: Body, class: Brick_Body, material: Stone, shape: box, size: [0.215, 0.1025, 0.065], mass: 2.50, rough: false}
    Half_Brick:
      components:
        - {category: Body, class: Brick_Body, material: Stone, shape: box, size: [0.1025, 0.1025, 0.065], mass: 1.20}
  Grinding_Stone:
    Whetstone:
      components:
        - {category: Body, class: Whetstone_Body, material: Stone, shape: box, size: [0.20, 0.05, 0.025], mass: 0.55}
    Grinding_Wheel:
      components:
        - {category: Body, class: Grinding_Wheel_Body, material: Stone, shape: cylinder, size: [0.125, 0.02], mass: 0.45}

  # ---------------------------------------------------------------- Wood
  Wood_Block:
    Wood_Block_Small:
      components:
        - {category: Body, class: Wood_Block_Body, material: Wood, shape: box, size: [0.10, 0.05, 0.05], mass: 0.13}
    Wood_Block_Large:
      components:
        - {category: Body, class: Wood_Block_Body, material: Wood, shape: box, size: [0.20, 0.10, 0.10], mass: 1.00}
  Plank:
    Pine_Plank:
      components:
        - {category: Body, class: Plank_Body, material: Wood, shape: box, size: [0.60, 0.10, 0.02], mass: 0.60}
    Oak_Plank:
      components:
        - {category: Body, class: Plank_Body, material: Wood, shape: box, size: [0.40, 0.09, 0.02], mass: 0.46}
  Dowel:
    Wood_Dowel_10mm:
      components:
        - {category: Body, class: Dowel_Body, material: Wood, shape: cylinder, axis: x, size: [0.01, 0.30], mass: 0.015}
    Wood_Dowel_25mm:
      components:
        - {category: Body, class: Dowel_Body, material: Wood, shape: cylinder, axis: x, size: [0.025, 0.50], mass: 0.16}
  Cutting_Board:
    Wooden_Cutting_Board:
      components:
        - {category: Body, class: Plank_Body, material: Wood, shape: box, size: [0.35, 0.25, 0.02], mass: 1.05}

  # ---------------------------------------------------------------- Rubber
  Rubber_Ball:
    Rubber_Ball_Small:
      components:
        - {category: Body, class: Rubber_Ball_Body, material: Rubber, shape: sphere, size: [0.04], mass: 0.035, stiffness_N_per_m: 4500}
    Rubber_Ball_Large:
      components:
        - {category: Body, class: Rubber_Ball_Body, material: Rubber, shape: sphere, size: [0.10], mass: 0.12, stiffness_N_per_m: 2000}
    Stress_Ball_1:
      components:
        - {category: Body, class: Stress_Ball_Body, material: Rubber, shape: sphere, size: [0.065], mass: 0.03, stiffness_N_per_m: 600}
  O_Ring:
    O_Ring_Small:
      components:
        - {category: Body, class: O_Ring_Body, material: Rubber, shape: cylinder, size: [0.02, 0.0025], mass: 0.0005}
    O_Ring_Large:
      components:
        - {category: Body, class: O_Ring_Body, material: Rubber, shape: cylinder, size: [0.08, 0.005], mass: 0.006}

  # ---------------------------------------------------------------- Leather
  Tool_Belt:
    Leather_Tool_Belt:
      components:
        - {category: Body, class: Tool_Belt_Body, material: Leather, shape: box, size: [0.30, 0.12, 0.08], mass: 0.80}

  # ---------------------------------------------------------------- Fabric
  Rag:
    Cotton_Rag:
      components:
        - {category: Body, class: Rag_Body, material: Fabric, shape: box, size: [0.15, 0.08, 0.02], mass: 0.05}
    Microfiber_Cloth:
      components:
        - {category: Body, class: Rag_Body, material: Fabric, shape: box, size: [0.15, 0.10, 0.01], mass: 0.03}
  Bag:
    Canvas_Tool_Bag:
      components:
        - {category: Body, class: Bag_Body, material: Fabric, shape: box, size: [0.40, 0.22, 0.25], mass: 0.90}
        - {category: Handle, class: Bag_Handle, material: Fabric, shape: box, size: [0.25, 0.03, 0.01], mass: 0.02, mount: top}
    Drawstring_Bag:
      components:
        - {category: Body, class: Bag_Body, material: Fabric, shape: box, size: [0.25, 0.12, 0.08], mass: 0.30}

  # ---------------------------------------------------------------- Cleaning and packaging (deformable)
  Sponge:
    Kitchen_Sponge:
      components:
        - {category: Body, class: Sponge_Body, material: Plastic, shape: box, size: [0.11, 0.07, 0.04], mass: 0.012, stiffness_N_per_m: 600, porous: true}
    Sanding_Sponge:
      components:
        - {category: Body, class: Sanding_Sponge_Body, material: Plastic, shape: box, size: [0.10, 0.07, 0.025], mass: 0.02, stiffness_N_per_m: 1500, rough: true}
  Foam_Block:
    Packaging_Foam:
      components:
        - {category: Body, class: Foam_Body, material: Plastic, shape: box, size: [0.20, 0.12, 0.05], mass: 0.03, stiffness_N_per_m: 1000, porous: true}
    Dense_Foam_Block:
      components:
        - {category: Body, class: Foam_Body, material: Plastic, shape: box, size: [0.20, 0.10, 0.05], mass: 0.04, stiffness_N_per_m: 2000, porous: true}

  # ---------------------------------------------------------------- Knobs and valves
  Knob:
    Control_Knob:
      components:
        - {category: Body, class: Knob_Body_Plastic, material: Plastic, shape: cylinder, size: [0.03, 0.018], mass: 0.008}
    Knurled_Knob:
      components:
        - {category: Body, class: Knob_Body_Metal, material: Metal, shape: cylinder, size: [0.04, 0.02], mass: 0.10, rough: true}
  Valve:
    Ball_Valve:
      components:
        - {category: Body, class: Valve_Body, material: Metal, shape: box, size: [0.065, 0.035, 0.045], mass: 0.25, rough: true}
        - {category: Handle, class: Valve_Handle, material: Metal, shape: box, size: [0.10, 0.02, 0.006], mass: 0.04, mount: top}
    Gate_Valve:
      components:
        - {category: Body, class: Valve_Body, material: Metal, shape: box, size: [0.09, 0.06, 0.12], mass: 0.95, rough: true}
        - {category: Handle, class: Valve_Handle, material: Metal, shape: cylinder, size: [0.07, 0.01], mass: 0.10, mount: top}
  Valve_Cap:
    Tyre_Valve_Cap:
      components:
        - {category: Head, class: Valve_Cap_Head, material: Plastic, shape: cylinder, size: [0.0095, 0.012], mass: 0.0009, thread_seat_Nm: 1.5}
    Large_Valve_Cap:
      components:
        - {category: Head, class: Valve_Cap_Head, material: Plastic, shape: cylinder, size: [0.016, 0.018], mass: 0.003, thread_seat_Nm: 2.0}

  # ---------------------------------------------------------------- Adhesives and tapes
  Caulk_Tube:
    Silicone_Caulk_Tube:
      components:
        - {category: Body, class: Caulk_Tube_Body, material: Plastic, shape: cylinder, size: [0.035, 0.16], mass: 0.10, stiffness_N_per_m: 2500}
        - {category: Lid, class: Bottle_Cap, material: Plastic, shape: cylinder, size: [0.015, 0.015], mass: 0.002, lid: lift, hold_N: 2.0}
  Glue:
    Super_Glue_Tube:
      components:
        - {category: Body, class: Glue_Tube_Body, material: Metal, shape: cylinder, size: [0.015, 0.06], mass: 0.005, stiffness_N_per_m: 3000}
        - {category: Lid, class: Bottle_Cap, material: Plastic, shape: cylinder, size: [0.01, 0.015], mass: 0.001, lid: lift, hold_N: 2.0}
    Wood_Glue_Bottle:
      components:
        - {category: Body, class: Squeeze_Bottle_Body, material: Plastic, shape: cylinder, size: [0.055, 0.15], mass: 0.27, stiffness_N_per_m: 2500}
        - {category: Lid, class: Bottle_Cap, material: Plastic, shape: cylinder, size: [0.025, 0.025], mass: 0.004, lid: lift, hold_N: 3.0}
  Tape_Roll:
    Duct_Tape_Roll:
      components:
        - {category: Body, class: Tape_Roll_Body, material: Plastic, shape: cylinder, size: [0.11, 0.048], mass: 0.25}
    Electrical_Tape_Roll:
      components:
        - {category: Body, class: Tape_Roll_Body, material: Plastic, shape: cylinder, size: [0.05, 0.019], mass: 0.03}

  # ---------------------------------------------------------------- Workshop fixtures
  Vice:
    Bench_Vice:
      components:
        - {category: Body, class: Vice_Body, material: Metal, shape: box, size: [0.20, 0.10, 0.09], mass: 1.90}

  # ---------------------------------------------------------------- In the factory, not in the knowledge graph
  Wire_Stripper:
    Wire_Stripper_1:
      in_seed: false
      components:
        - {category: Handle, class: Wire_Stripper_Handle, material: Plastic, shape: box, size: [0.12, 0.05, 0.016], mass: 0.07}
        - {category: Head, class: Wire_Stripper_Head, material: Metal, shape: box, size: [0.06, 0.025, 0.01], mass: 0.08}
  Thread_Locker_Glue:
    Thread_Locker_Glue_1:
      in_seed: false
      components:
        - {category: Body, class: Thread_Locker_Body, material: Plastic, shape: cylinder, size: [0.025, 0.06], mass: 0.02, stiffness_N_per_m: 3000}
        - {category: Lid, class: Bottle_Cap, material: Plastic, shape: cylinder, size: [0.018, 0.02], mass: 0.002, lid: lift, hold_N: 2.5}
  Torque_Wrench:
    Torque_Wrench_1:
      in_seed: false
      components:
        - {category: Handle, class: Torque_Wrench_Handle, material: Metal, shape: cylinder, axis: x, size: [0.03, 0.35], mass: 0.90, rough: true}
        - {category: Head, class: Torque_Wrench_Head, material: Metal, shape: box, size: [0.05, 0.04, 0.035], mass: 0.25}
