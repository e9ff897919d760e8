//! `portpilot-trainer`: shared recurrent PPO with curriculum over the simulator, baselines, ablations, evaluation and the report.
