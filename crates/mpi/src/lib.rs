//! Sweeps and DEM points over MPI ranks (behind the mpi feature of the sweep binary).
