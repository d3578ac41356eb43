"""Drake systems of the closed servo loop: features, reference, controller, camera-to-joints,
free-flying camera, recorder. Each is a LeafSystem with documented ports."""
