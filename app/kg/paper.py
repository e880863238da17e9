"""The paper's Tables 1–2 (entity and triple counts of its IRMKG), the yardstick for our seed graph."""

PAPER_ENTITIES = {
    "Object_Class": 96,
    "Object_Instance": 170,
    "Component_Category": 5,
    "Component_Class": 142,
    "Material_Class": 11,
    "Task_Category": 9,
    "Task_Class": 391,
    "Task_Instance": 624,
    "Gripper_Type": 5,
    "Grasping_Force": 3,
}

PAPER_TRIPLES = {
    "Instantiate_Object": 170,
    "Specify_Component": 142,
    "Is_Component_Of": 236,
    "Make": 142,
    "Specify_Task": 391,
    "Instantiate_Task": 624,
    "Include": 624,
    "Which_Gripper": 624,
    "Which_Force": 624,
    "Which_Component": 624,
}
