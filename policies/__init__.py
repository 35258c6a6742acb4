"""Learning stack (graph MAPPO) for gym_uav_formation. Filled in by the policies issue; torch is imported only here."""
