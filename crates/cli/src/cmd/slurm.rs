//! `sweep submit --slurm PROFILE`: render (and submit) a pilot-allocation sbatch file.
//! Not yet implemented.
