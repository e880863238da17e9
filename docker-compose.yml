# One SQLite file on a named volume, shared by the containers of this project.
services:
  irmkg:
    build: .
    image: irmkg:latest
    environment:
      IRMKG_DATA_DIR: /data
    volumes:
      - irmkg-data:/data

volumes:
  irmkg-data:
