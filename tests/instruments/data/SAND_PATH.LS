/PROG  SAND_PATH
/ATTR
OWNER		= MNEDITOR;
COMMENT		= "sanding";
PROG_SIZE	= 0;
CREATE		= DATE 19-05-21  TIME 09:30:00;
MODIFIED	= DATE 19-05-21  TIME 09:30:00;
FILE_NAME	= ;
VERSION		= 0;
LINE_COUNT	= 0;
MEMORY_SIZE	= 0;
PROTECT		= READ_WRITE;
STORAGE		= SHADOW;
TCD:  STACK_SIZE	= 0,
      TASK_PRIORITY	= 50,
      TIME_SLICE	= 0,
      BUSY_LAMP_OFF	= 0,
      ABORT_REQUEST	= 0,
      PAUSE_REQUEST	= 0;
DEFAULT_GROUP	= 1,*,*,*,*;
CONTROL_CODE	= 00000000 00000000;
/MN
 :  UFRAME_NUM=0 ;
 :  UTOOL_NUM=0 ;
 : J P[1:approach] 25% FINE ;
 : L P[2] 500mm/sec CNT50 ;
 : L P[3] 1200cm/min CNT50 ;
 : C P[4:via]
 :  P[5] 20inch/min FINE ;
 : L P[2] 45deg/sec CNT10 ;
 : L P[1:approach] 800msec FINE ACC50 ;
/POS
P[1:"approach"]{
   GP1:
   UF : 0, UT : 0,     CONFIG : 'N U T, 0, 0, 0',
   X =  1200.000 mm,   Y =     0.000 mm,   Z =   600.000 mm,
   W =   180.000 deg,  P =    -0.000 deg,  R =     0.000 deg
};
P[2]{
   GP1:
   UF : 0, UT : 0,     CONFIG : 'N U T, 0, 0, 0',
   X =  1300.000 mm,   Y =  -100.000 mm,   Z =   450.000 mm,
   W =   180.000 deg,  P =     0.000 deg,  R =    15.000 deg
};
P[3]{
   GP1:
   UF : 0, UT : 0,     CONFIG : 'N U T, 0, 0, 0',
   X =  1350.000 mm,   Y =   100.000 mm,   Z =   450.000 mm,
   W =   180.000 deg,  P =     0.000 deg,  R =   -15.000 deg
};
P[4:"via"]{
   GP1:
   UF : 0, UT : 0,     CONFIG : 'N U T, 0, 0, 0',
   X =  1400.000 mm,   Y =   150.000 mm,   Z =   450.000 mm,
   W =   180.000 deg,  P =     0.000 deg,  R =     0.000 deg
};
P[5]{
   GP1:
   UF : 0, UT : 0,     CONFIG : 'F U T, 0, 0, 0',
   X =  1450.000 mm,   Y =   100.000 mm,   Z =   450.000 mm,
   W =   180.000 deg,  P =     0.000 deg,  R =     0.000 deg
};
/END
