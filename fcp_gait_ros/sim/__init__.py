"""PyBullet simulation of the FCP centipede (model, terrains, physics). See docs/simulation.md."""
