"""What the model is for: linearization, the operational-space model, coupling and gravity analysis."""
