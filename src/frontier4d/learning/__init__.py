"""Learning the frontier policies: double DQN (the learner :mod:`frontier4d.learning.dqn`, the loop
:mod:`frontier4d.learning.training`, checkpoints :mod:`frontier4d.learning.checkpoints`), DAgger imitation
of the tour teacher (:mod:`frontier4d.learning.imitate`), replay buffers and the learners of the
``weight`` and ``cnn`` baselines."""
