"""Control: Gaussian layers and GL approximators, the controllers and their adaptive laws, the impedance
model and the environment, and the offline fit on plain arrays. Imports ``model`` at most."""
