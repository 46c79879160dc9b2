"""Device kernels, one module per stage of a step (the host's order, engine/solver.py):

- ``neighbors``: per-world cell lists and Verlet rows;
- ``contact``: contact and cohesion forces, gathered per particle;
- ``bonds``: parallel bonds: formation, forces, breakage;
- ``integrate``: leapfrog with local damping;
- ``genesis``: a specimen's growth and settling, shared by the walled scenarios;
- ``sampling``: contact-force statistics for output (recomputed, not taken from the dynamics);
- ``periodic``: the periodic cell's rows, contacts and affine integration.

The force laws they call are ``@wp.func`` in engine/contact.py and engine/contact_tatara.py.
"""
