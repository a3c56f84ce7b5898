//! Prints the calibrated damping prefactor against LAMMPS's closed form and the restitution
//! each realises in a binary Hertz collision (docs/dem.md table).
fn main() {
    println!("e_target  c_calibrated  e(c_cal)  c_closed_form  e(c_closed_form)");
    for e in [0.1, 0.2, 0.5, 0.9] {
        let c = sweep_dem::calibrate_damping(e);
        let l = sweep_dem::lammps_damping(e);
        println!(
            "{e:<9} {c:<13.6} {:<9.5} {l:<14.6} {:.5}",
            sweep_dem::restitution_for_damping(c),
            sweep_dem::restitution_for_damping(l)
        );
    }
}
