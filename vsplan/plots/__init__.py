"""matplotlib figures: plans (`plan`), closed-loop runs (`runs`), the paper's figures (`paper`),
Drake diagrams (`diagram`). Every function returns a `matplotlib.figure.Figure` or draws on the
axes it is given; nothing here uses pyplot's global state."""
