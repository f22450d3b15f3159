"""Controllers: one module per family, each kind reading its own study table.

- :mod:`.base`: the contract (:class:`~.base.Controller`, :class:`~.base.DesignContext`);
  :mod:`._spec` what a kind reads from its table; :mod:`.registry` kind names → classes;
  :mod:`.tunables` and :mod:`.summary` what sensitivities and ``reatool design`` ask;
- :mod:`.basic` (passive, open-loop, state feedback), :mod:`.proportional`
  (proportional, feedforward), :mod:`.lqr`, :mod:`.sliding`, :mod:`.generation`;
- :mod:`.mpc` (model predictive control and its back ends), :mod:`.learning` (neural
  network, adaptive fuzzy);
- :mod:`.weights` (weights and gains between file units and SI), :mod:`.stability`
  (the sampled, delayed proportional loop).
"""
