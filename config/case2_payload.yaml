# Case 2 of the paper's Section IV: a 10 kg payload on the joint.
# The paper does not say where the payload sits; the lever arm is plant.payload_lever_arm
# (default 0.2 m), which adds m g l sin(theta) to T_l and m l^2 to J_l in (7).
/**/plant_sim:
  ros__parameters:
    plant:
      payload_mass_kg: 10.0
