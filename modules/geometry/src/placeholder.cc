namespace percept::geometry {}
