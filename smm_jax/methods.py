"""The methods, as config overrides on the one trainer: SMM, SAC, and SAC plus a baseline's bonus.
Plain data (no jax), so the CLI's ``--help`` can list them without importing jax."""

# SAC's reward: the env's alone, with SMM's three terms off. Leaves of the config, so a vmapped
# group of runs can hold SAC beside SMM with one skill (experiments) or adapt a trained mixture.
SAC_REWARD = {"smm.state_entropy_coeff": 0.0, "smm.latent_conditional_entropy_coeff": 0.0,
              "smm.latent_entropy_coeff": 0.0}

METHOD_DEFAULTS = {
    "smm": {},
    "sac": {"smm.num_skills": 1, **SAC_REWARD},
    # the baselines: SAC plus a bonus, with the released code's settings (configs/*_manipulation.json):
    # count c = 10; pseudocount weight 1 with c / sqrt(n) = 1 / sqrt(n) in its pseudo-count; ICM weight 1
    "count": {"smm.num_skills": 1, **SAC_REWARD, "bonus.kind": "count", "bonus.coeff": 10.0},
    "pseudocount": {"smm.num_skills": 1, **SAC_REWARD, "bonus.kind": "pseudocount", "bonus.coeff": 1.0,
                    "bonus.pg_scale": 1.0, "bonus.pg_decay": True, "density.kind": "vae"},
    "icm": {"smm.num_skills": 1, **SAC_REWARD, "bonus.kind": "icm", "bonus.coeff": 1.0},
}
METHODS = tuple(METHOD_DEFAULTS)
