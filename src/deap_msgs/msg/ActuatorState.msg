# Ground truth of the simulated actuator (deap_sim/plant on /sim/actuator_state).

std_msgs/Header header

# High voltage applied across the film, V_kv of Eq. 12 [V].
float64 voltage_v
# The film's force along y (Eqs. 6-9, 13), before the clamp mode: what the film
# pulls with, not what the load cell senses while the clamp rings; equal to
# load_cell_force_n at rest [N].
float64 force_n
# Force the load cell senses along y: the film's force through the clamp and
# load-cell mode (deap_model.clamp_mode, 40 Hz), before sensor noise [N].
float64 load_cell_force_n
# Electrostatic part of the force, Eq. 13, summed over the layers [N].
float64 electrostatic_force_n
# Thickness of one film layer, z of Eqs. 1 and 9 [m].
float64 thickness_m
# In-plane stretches of the film (1 = unstretched) [-].
float64 stretch_x
float64 stretch_y
# Electric field across one layer, V/z [V/m].
float64 electric_field_v_per_m
# Maxwell pressure, Eq. 1 [Pa].
float64 maxwell_pressure_pa
# True once the film has broken down; latched until the plant is reset.
bool breakdown
