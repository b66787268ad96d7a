"""Training: the co-imitation loop and what it is made of, and expert training.

:class:`~coil.train.problem.Problem` builds the imitation problem (environments, features,
demonstrations, rewarder, optimiser) from a config; :class:`~coil.train.loop.CoImitation` runs
it (blocks of episodes per body, SAC and rewarder updates, the optimiser's history);
:mod:`callbacks` are the observers of a loop (files, checkpoints, progress), which read it
through a Protocol; :mod:`compiled_step` is the compiled learning step (a second, fused
implementation of SAC's and SAIL's updates); :mod:`probes` scores candidate bodies with the
current policy; :mod:`sweep` plans and executes many runs; :mod:`expert` trains and records the
demonstrators (plain SAC on an environment's own reward, on the same callbacks).
"""
