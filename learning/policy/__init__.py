"""The diffusion policy on SCFields: observations, network, DDPM/DDIM with diffusers, closed-loop agent."""
